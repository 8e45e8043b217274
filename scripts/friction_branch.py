"""Follow a friction solve's branch in the coefficient mu by pseudo-arclength continuation.

A cold solve with friction that fails is no proof that the rod lengths have no frictional
equilibrium. This script starts from the frictionless solution (mu = 0, which the friction NLP
reproduces exactly) and follows the solution curve g(x, mu) = 0 in the pair (x, mu) by
pseudo-arclength continuation: a tangent predictor and a chord Newton corrector on the bordered
system [g; t . (y - y_predicted)] = 0, with y = (x, mu) and t the unit tangent. Each branch point's
bordered Jacobian is factorised once, for its tangent and as the next corrector's chord matrix
(refactorised only where the residual falls by less than half). Unlike a ramp in mu, it passes
turning points, where mu reaches a largest value and the branch turns back. With --adaptive the
step doubles after a corrector that needed no new factorisation and at most 3 iterations (up to
--max-step), else grows by 1.5 or stays put; it halves after a failed one.

It prints every turning point (fold) it passes and reports where the branch ends and why: it
reaches the target mu (an equilibrium exists), it turns back at a fold and returns to mu = 0
(along this branch no equilibrium exists beyond the largest mu it reached), the rod forces diverge
(the largest base force passes --force-limit), or the corrector fails at the smallest step (the
branch is lost: reported as such, not as a proof).

    python scripts/friction_branch.py --beta 0 1.5708 --disks 4 \
        --set friction.contact_friction=true --set friction.spring_tension=0.5 --set friction.spring_anchors="'folded'"
    python scripts/friction_branch.py --no-direct --disks 8 --beta 1.5708 1.5708 --adaptive --max-step 1 \
        --max-steps 4000 --set friction.contact_friction=true --set friction.spring_tension=0.5 \
        --set friction.spring_anchors="'folded'"

The problem is the paper's robot file with the given overrides, at configuration
[beta_1, phi_1, beta_2, phi_2] = [--beta[0], --phi[0], --beta[1], --phi[1]] and an optional tip
mass (--mass, along --direction).
"""

from __future__ import annotations

import argparse
import functools
from dataclasses import replace

import casadi as ca
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from rodbot import ForwardSolver, SolverOptions, load_problem
from rodbot.studies import PAPER_PROBLEM, configured

# progress of a long run, flushed so that it shows in a file as it comes
say = functools.partial(print, flush=True)


class Branch:
    """g(x, mu) = 0 of a built friction NLP, with its Jacobians in x and in mu."""

    def __init__(self, solver: ForwardSolver, problem) -> None:
        nlp = solver.nlp
        self.solver, self.problem, self.nlp = solver, problem, nlp
        self.params = solver.parameter_values(problem)
        self.mu_index = nlp.parameters.index("friction_coefficients")
        g = nlp.g
        self.g = ca.Function("g", [nlp.x, nlp.p], [g])
        self.jx = ca.Function("jx", [nlp.x, nlp.p], [ca.jacobian(g, nlp.x)])
        mu = nlp.parameters.symbols["friction_coefficients"]
        self.jmu = ca.Function("jmu", [nlp.x, nlp.p], [ca.mtimes(ca.jacobian(g, mu), ca.DM.ones(mu.numel()))])
        self.forces = ca.Function("forces", [nlp.x, nlp.p], [nlp.actuation_force_jacobians(nlp.x, nlp.p)[0]])

    def p(self, mu: float) -> np.ndarray:
        out = np.array(self.params)
        out[self.mu_index] = mu
        return out

    def residual(self, y: np.ndarray) -> np.ndarray:
        return np.asarray(self.g(y[:-1], self.p(y[-1]))).ravel()

    def jacobian(self, y: np.ndarray) -> sp.csc_matrix:
        p = self.p(y[-1])
        jx = sp.csc_matrix(self.jx(y[:-1], p).tocsc())
        jmu = np.asarray(self.jmu(y[:-1], p)).ravel()
        return sp.hstack([jx, sp.csc_matrix(jmu[:, None])]).tocsc()

    def largest_force(self, y: np.ndarray) -> float:
        return float(np.abs(np.asarray(self.forces(y[:-1], self.p(y[-1])))).max())


def weights(size: int) -> np.ndarray:
    """Weights of the arclength norm: the scaled unknowns share one unit between them, mu has one.

    Without them the thousands of unknowns (the friction law's signs swing by order one as
    crossings begin to slip) would take all of the arclength, and mu would creep.
    """
    w = np.full(size, 1.0 / (size - 1))
    w[-1] = 1.0
    return w


def tangent_from(lu: spla.SuperLU, size: int, w: np.ndarray) -> np.ndarray:
    """Unit tangent (in the weighted norm) from a factorised bordered matrix [J; (w t_prev)ᵀ]."""
    rhs = np.zeros(size)
    rhs[-1] = 1.0
    t = lu.solve(rhs)
    return t / np.sqrt(np.sum(w * t * t))


def bordered_lu(branch: Branch, z: np.ndarray, row: np.ndarray) -> spla.SuperLU:
    """Factorisation of the bordered matrix [J(z); row] (row: the arclength equation's gradient)."""
    return spla.splu(sp.vstack([branch.jacobian(z), sp.csr_matrix(row[None, :])]).tocsc())


def correct(branch: Branch, predicted: np.ndarray, row: np.ndarray, lu: spla.SuperLU,
            max_iterations: int = 12, max_factorisations: int = 4) -> tuple[np.ndarray | None, int, int]:
    """Chord Newton corrector on [g(z); row · (z - predicted)] = 0 from `predicted`.

    It iterates with the factorisation `lu` (of the bordered matrix at the last branch point) and
    refactorises at the current iterate whenever the residual falls by less than half in one
    iteration. Returns the converged point (None if it failed), the iterations and the
    factorisations it took.
    """
    z = predicted.copy()
    previous = np.inf
    factorisations = 0
    for iteration in range(max_iterations):
        r = np.r_[branch.residual(z), row @ (z - predicted)]
        size = np.abs(r).max()
        if not np.isfinite(size):
            return None, iteration, factorisations
        if size < 1e-9:
            return z, iteration, factorisations
        if size > 0.5 * previous:
            if factorisations == max_factorisations:
                return None, iteration, factorisations
            lu = bordered_lu(branch, z, row)
            factorisations += 1
        previous = size
        z = z - lu.solve(r)
    return None, max_iterations, factorisations


def follow(branch: Branch, y: np.ndarray, target: float, step: float, min_step: float, force_limit: float,
           max_steps: int, max_step: float = 0.2, adaptive: bool = False) -> None:
    """Follow the branch from `y` = (x, mu) toward mu = `target`, printing what it meets.

    Each step factorises the bordered Jacobian once at the new point, for its tangent and as the
    corrector's chord matrix of the next step. The step grows by 1.5 after every converged
    corrector (up to `max_step`) and halves after a failed one; with `adaptive` it grows by 2
    after a corrector that needed no new factorisation and at most 3 iterations, and stays put
    after one that needed more than one new factorisation.
    """
    w = weights(y.size)
    t = np.zeros_like(y)
    t[-1] = 1.0
    lu = bordered_lu(branch, y, w * t)
    t = tangent_from(lu, y.size, w)
    history: list[tuple[float, float]] = []
    folds: list[float] = []
    total_factorisations = 1
    for k in range(max_steps):
        z, iterations, factorisations = correct(branch, y + step * t, w * t, lu)
        total_factorisations += factorisations
        if z is None:
            step /= 2
            if step < min_step:
                say(f"branch lost: the corrector failed at step {min_step:g} near mu = {y[-1]:.4f} "
                    f"(largest rod force {branch.largest_force(y):.1f} N); not a proof of no equilibrium")
                return
            continue
        lu = bordered_lu(branch, z, w * t)
        total_factorisations += 1
        new_t = tangent_from(lu, y.size, w)
        force = branch.largest_force(z)
        history.append((z[-1], force))
        if k % 5 == 0 or new_t[-1] * t[-1] < 0:
            say(f"  step {k:3d}: mu = {z[-1]:.4f}, dmu/ds = {new_t[-1]:+.3e}, largest rod force {force:9.2f} N, "
                f"step {step:.3g}, {iterations} iterations, {total_factorisations} factorisations so far")
        if new_t[-1] * t[-1] < 0:
            turn = "back (mu falls beyond it)" if t[-1] > 0 else "forward again (mu rises)"
            folds.append(z[-1])
            say(f"FOLD: the branch turns {turn} at mu = {z[-1]:.4f} (largest rod force {force:.1f} N)")
        if z[-1] >= target and y[-1] < target:
            say(f"REACHED mu = {target:g} after {k + 1} steps and {len(folds)} turning points "
                f"(largest rod force {force:.1f} N, {total_factorisations} factorisations): an equilibrium exists")
            return
        if force > force_limit:
            say(f"FORCES DIVERGE: largest rod force {force:.1f} N > {force_limit:g} N at mu = {z[-1]:.4f} "
                f"(largest mu on the branch {max(h[0] for h in history):.4f})")
            return
        if z[-1] < 0:
            say(f"NO EQUILIBRIUM ON THIS BRANCH beyond mu_max = {max(h[0] for h in history):.4f}: it turned at "
                f"a fold and returned to mu = 0")
            return
        y, t = z, new_t
        if not adaptive:
            growth = 1.5
        elif factorisations == 0 and iterations <= 3:
            growth = 2.0
        elif factorisations <= 1:
            growth = 1.5
        else:
            growth = 1.0
        step = min(step * growth, max_step)
    say(f"stopped after {max_steps} steps at mu = {y[-1]:.4f} (largest mu {max(h[0] for h in history):.4f}, "
        f"largest rod force {history[-1][1]:.1f} N)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--disks", type=int, default=4)
    parser.add_argument("--beta", type=float, nargs=2, required=True)
    parser.add_argument("--phi", type=float, nargs=2, default=(0.0, 0.0))
    parser.add_argument("--mass", type=float, default=0.0, help="tip mass [kg]")
    parser.add_argument("--direction", type=float, nargs=3, default=(1.0, 0.0, 0.0))
    parser.add_argument("--set", action="append", default=[], help="problem-file override")
    parser.add_argument("--step", type=float, default=0.05)
    parser.add_argument("--min-step", type=float, default=1e-5)
    parser.add_argument("--force-limit", type=float, default=1e4, help="N")
    parser.add_argument("--max-steps", type=int, default=1000)
    parser.add_argument("--max-step", type=float, default=0.2, help="largest arclength step")
    parser.add_argument("--adaptive", action="store_true",
                        help="grow the step by 2 where the corrector converges without refactorising")
    parser.add_argument("--no-direct", action="store_true", help="skip the direct solve at the target mu")
    args = parser.parse_args()
    problem = load_problem(PAPER_PROBLEM, [f"modules[0].disks={args.disks}", f"modules[1].disks={args.disks}",
                                           *args.set])
    quadruple = (args.beta[0], args.phi[0], args.beta[1], args.phi[1])
    problem = configured(problem, quadruple, args.mass, tuple(args.direction))
    target = problem.friction.coefficient
    solver = ForwardSolver(problem, SolverOptions(verify=False))
    direct = None if args.no_direct else solver.solve(problem)
    if direct is not None:
        say(f"direct solve at mu = {target:g}: {direct.status.value}; {direct.message[:200]}")
    start = solver.solve(problem.with_friction(replace(problem.friction, coefficient=0.0)))
    assert start.success, start.message
    branch = Branch(solver, problem)
    say(f"following the branch from mu = 0 to {target:g} ({solver.nlp.variable_count} unknowns)")
    follow(branch, np.r_[start.solution, 0.0], target, args.step, args.min_step, args.force_limit, args.max_steps,
           args.max_step, args.adaptive)


if __name__ == "__main__":
    main()
