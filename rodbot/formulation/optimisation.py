"""Optimisation on the statics NLP: promoted inputs, limits and objectives, as symbols.

The statics equations ``g(x, p) = 0`` of :class:`StaticsNLP`, built once, stay
the equality constraints. Chosen inputs become decision variables next to the
equilibrium state ``x`` through :meth:`ParameterRegistry.substitute`:

- the rod lengths, ``L = L_ref + LENGTH_SCALE * u`` (``u`` dimensionless);
- or the module configurations ``c = [beta_1, phi_1, beta_2, phi_2, ...]``
  [rad], with the rod lengths of constant-curvature kinematics,
  ``L = L_ref + A [beta_w cos phi_w, beta_w sin phi_w]_w``
  (:func:`rodbot.description.configuration.length_change_matrix`);
- the tendon actuation, tensions ``T = TENSION_SCALE * v`` (or retractions
  ``LENGTH_SCALE * v``), ``v`` dimensionless;
- a load scale ``s``: the disk wrenches become ``W_fixed + F s W_unit`` with
  ``F`` the NLP's force scale and both wrench tables new parameters;
- any other parameter block, through a :class:`Promotion` (its unknowns, their
  scales, and the expressions that replace the blocks).

The unknowns ``w`` are ``x`` and then each promotion's unknowns, in order
(:attr:`OptimisationNLP.unknown_slices`).

Inequality rows, each scaled to order one, sit after the statics rows of
``g``; which of them bind is chosen at solve time through their bounds (an
unlimited row gets infinite bounds), so one Ipopt solver serves every set of
limits:

- ``force``: each actuation rod's axial base force, by ``F``;
- ``tendon_tension`` (displacement control): each tendon's tension, an
  unknown of the statics, bounded above as an unknown (``on_unknowns``), in
  units of ``F``; it is never negative, since the slack law (the smoothed
  Fischer-Burmeister equation, an equality of the statics) holds it positive;
- ``stress``: at every node of every rod (each element's start, its
  collocation points and its end), the largest normal stress of the
  section, ``|m_b| r / I + |N| / A``, at most the allowable ``sigma`` (a
  parameter per rod); ``m_b`` is the moment minus its component along the
  section's normal, ``N`` the axial force. As smooth rows, for each sign of
  ``N``: ``((r / I)^2 |m_b|^2 - (sigma -+ N / A)^2) / S^2 <= 0`` and
  ``(+-N / A - sigma) / S <= 0``, with ``S`` the material's allowable (or
  ``E / 100``). ``|m_b|`` itself is not differentiable on a straight rod,
  and a smoothed one made Ipopt stall at the unloaded start of a capacity
  search;
- ``deflection``: ``|p_tip - p_ref|^2 / L^2`` with the reference tip a parameter;
- ``target_distance``: ``|p_tip - p_target|^2 / L^2``;
- ``tip_box`` (built only when asked for): the tip's offset from the target,
  ``(p_tip - p_target) / L``, one row per axis: equal bounds of zero put the tip exactly at the
  target, a box of bounds around zero keeps it in a region (linear rows, unlike the squared
  distance, whose gradient vanishes at zero distance). Unused, these rows are not free: with
  infinite bounds on both sides they made a best-configuration IK fail in Ipopt's step
  computation, so an optimisation carries them only when it is built for them.

With ``compliance=True`` the NLP also carries the tangent of the equilibrium
along a tip force, so that the tip compliance along a direction ``d`` is a
smooth function of the unknowns and can be an objective: tangent unknowns
``t`` (one per statics unknown) with the linearised statics as equality rows
after the limit rows,

    (dg/dx) t + (dg/dF_tip) d F = 0,        c = d . (x_scale t)_tip / F   [m/N],

``F`` the NLP's force scale (so ``t`` is the state change per ``F`` of tip
force along ``d``, of order one). The rows are the equilibrium's own Jacobian
applied to ``t`` (``casadi.jtimes``), so ``c`` is the compliance of the robot
with its actuation held, the same quantity as
:func:`rodbot.tasks.sensitivity.compliance_along` (which solves the same linear
system once at a given equilibrium). The exact Hessian then holds second
derivatives of the statics times ``t``: the symbolic build takes about three
times as long, so the tangent is built only when asked for.

The objective is a weighted sum whose weights are parameters:

    f = w_pose (|p_tip - p_target|^2 + l_o^2 * 4 |vec(q_target^* q_tip)|^2) / (2 e^2)
        - w_load s
        + w_energy U / (F L)
        + w_actuation (|(L - L_0) / LENGTH_SCALE|^2 + |(T - T_0) / TENSION_SCALE|^2) / 2
        + w_compliance c F / L

with ``e = POSE_SCALE``, ``l_o`` the orientation weight [m/rad] (the second
term is the squared rotation angle for small angles), ``U`` the elastic energy
of every rod (Gauss quadrature over the collocation points of
``m^T C_bt m + n^T C_se n`` halves, C in the section frame) and ``L_0`` a
reference actuation (the current one), ``T_0`` likewise for the tendons (with
``LENGTH_SCALE`` for retractions).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import Literal

import casadi as ca
import numpy as np

from rodbot.description.configuration import length_change_matrix, rod_lengths_to_configuration
from rodbot.description.problem import Problem
from rodbot.formulation.statics_nlp import StaticsNLP
from rodbot.formulation.symbols import ParameterRegistry
from rodbot.model.quaternion import quaternion_axis, quaternion_conjugate, quaternion_product, quaternion_to_matrix
from rodbot.model.rod import MOMENT, QUATERNION

LENGTH_SCALE = 1e-3  # m: unit of the rod-length unknowns and of the actuation regulariser
POSE_SCALE = 1e-3  # m: unit of the tip error in the objective
TENSION_SCALE = 1.0  # N: unit of the tendon-tension unknowns and of their regulariser

LimitKind = Literal["stroke", "force", "stress", "deflection", "target_distance", "tip_box", "tension",
                    "retraction", "tendon_tension"]
Side = Literal["lower", "upper"]
WEIGHTS = ("pose", "load", "energy", "actuation", "compliance")


@dataclass(frozen=True)
class LimitRow:
    """One inequality row of the optimisation (or a bounded unknown, for strokes).

    Attributes
    ----------
    kind : {"stroke", "force", "stress", "deflection", "target_distance", "tip_box", "tension", "retraction",
           "tendon_tension"}
    rod : str
        The rod (or tendon) it belongs to (``""`` for the tip rows).
    row : int
        Row in the optimisation's g (for strokes, tensions and retractions: entry of its unknowns w).
    scale : float
        Physical value of one unit of the row (N, Pa, m^2 or m).
    rod_index : int
        Index of the rod in ``nlp.topology.rods`` (-1 for the tip rows).
    sign : int
        For stress rows: the sign of ``N`` the row limits (+1: tension side).
    node : int
        For stress rows: the node (an entry of ``node_arc_lengths`` and ``node_stresses``).
    axial : bool
        For stress rows: the row of ``|N| / A`` alone (else the bending row).
    """

    kind: LimitKind
    rod: str
    row: int
    scale: float
    rod_index: int = -1
    sign: int = 0
    node: int = -1
    axial: bool = False
    on_unknowns: bool = False
    actuator: int = -1


@dataclass(frozen=True)
class Promotion:
    """New unknowns of the optimisation that replace parameter blocks of the statics NLP.

    Parameters
    ----------
    name : str
        Names the unknowns (``"rod_lengths"``, ``"configuration"``, ``"load"``, or a task's own).
    unknowns : casadi.SX
        The new symbols, shape (k, 1), of order one.
    scale : numpy.ndarray
        Physical value of one unit of each unknown, shape (k,) (m, rad, N, ...): bounds given in
        physical units are divided by it.
    replaces : mapping of str to casadi.SX
        Statics parameter block -> the expression that replaces it (same shape as the block), in
        the unknowns and possibly in task parameters.
    value : callable, optional
        ``value(problem)``: the unknowns (scaled) at a problem's own inputs, for starting points
        (the load's start is the optimiser's ``load`` argument instead).
    apply : callable, optional
        ``apply(problem, unknowns)``: the problem with the solved unknowns (scaled) in place, so
        that the result's equilibrium is assembled with them (the rod lengths, configuration and
        load are put in place by the optimiser itself).
    """

    name: str
    unknowns: ca.SX
    scale: np.ndarray
    replaces: Mapping[str, ca.SX] = field(default_factory=dict)
    value: Callable[[Problem], np.ndarray] | None = None
    apply: Callable[[Problem, np.ndarray], Problem] | None = None

    @property
    def size(self) -> int:
        """Number of unknowns."""
        return int(self.unknowns.numel())


@dataclass(frozen=True)
class _ElementNodes:
    """The nodes of one element: rod index, states (10, d + 2), forces (3, d + 2) [N],
    arc lengths (1, d + 2) [m] and the element's length [m]."""

    rod: int
    states: ca.SX
    forces: ca.SX
    arcs: ca.SX
    length: ca.SX


class OptimisationNLP:
    """Decision variables, constraints and objective of an optimisation on the statics NLP.

    Parameters
    ----------
    nlp : StaticsNLP
        The statics NLP (not modified).
    rod_lengths : bool
        Promote the actuation rod lengths to unknowns.
    load : bool
        Promote a load scale ``s`` to an unknown (disk wrenches
        ``W_fixed + F s W_unit``).
    configuration : bool
        Promote the module configurations ``[beta_w, phi_w]`` [rad] to unknowns (they set the
        rod lengths; not together with `rod_lengths`).
    promotions : sequence of Promotion
        Further promoted parameter blocks (after the load).
    tendons : bool
        Promote the tendon tensions (tension control) or retractions
        (displacement control) to unknowns (the promotion ``"tendons"``, before the load).
    compliance : bool
        Carry the equilibrium's tangent along a tip force (the promotion ``"tangent"``, last) and
        the tip compliance along ``compliance_direction`` as an objective term.
    tip_box : bool
        Build the ``tip_box`` rows (the tip's offset from the target, per axis).

    Attributes
    ----------
    w : casadi.SX
        All unknowns: ``x`` (scaled statics state), then ``u`` (rod_count) or
        the configuration (2 per module) if promoted, then ``v`` (tendon_count) if
        promoted, then ``s`` (1) if promoted, then the unknowns of `promotions`.
    promotions : list of Promotion
        Every promotion, in the order of its unknowns in ``w``.
    unknown_slices : dict of str to slice
        Where each promotion's unknowns sit in ``w``.
    p : casadi.SX
        All parameters: the statics parameters that stay parameters, then
        the task's (:attr:`task`).
    statics_names : list of str
        Statics parameter blocks that remain parameters, in registry order.
    task : ParameterRegistry
        The task's parameter blocks: ``target_position`` (3),
        ``target_quaternion`` (4), ``orientation_weight`` (1) [m/rad],
        ``weights`` (5: pose, load, energy, actuation, compliance), ``reference_rod_lengths``
        (rod_count) [m] (the actuation regulariser's L_0), ``reference_tendon_actuation``
        (tendon_count) [N or m] (its T_0), ``reference_tip`` (3)
        [m] (the deflection row's reference), ``allowable_stress`` (one per rod
        of the topology) [Pa], ``compliance_direction`` (3, a unit vector) and, with a promoted load,
        ``fixed_wrenches`` and ``unit_wrenches`` (6, disks).
    f : casadi.SX
        Objective.
    g : casadi.SX
        Statics rows (equalities), then the limit rows of :attr:`rows`.
    rows : list of LimitRow
        The inequality rows (and the stroke unknowns).
    tangent_rows : slice
        The rows of g that hold the tangent (empty without `compliance`); equalities.
    compliance_value : casadi.SX
        The tip compliance along ``compliance_direction`` [m/N] (zero without `compliance`).
    node_arc_lengths : casadi.Function
        (w, p) -> arc length of every stress node along its rod [m].
    node_stresses : casadi.Function
        (w, p) -> ``|m_b| r / I + N / A`` and ``|m_b| r / I - N / A`` of every node, interleaved [Pa].
    """

    def __init__(self, nlp: StaticsNLP, rod_lengths: bool = True, load: bool = False, configuration: bool = False,
                 promotions: Sequence[Promotion] = (), tendons: bool = False, compliance: bool = False,
                 tip_box: bool = False) -> None:
        if rod_lengths and configuration:
            raise ValueError("configuration: the rod lengths follow from the configuration; promote one of the two")
        self.nlp = nlp
        self.promotes_rod_lengths = rod_lengths
        self.promotes_configuration = configuration
        self.promotes_load = load
        self.promotes_tendons = tendons and bool(nlp.topology.tendons)
        robot = nlp.topology.robot
        n = nlp.variable_count
        self.task = ParameterRegistry()
        task = self.task
        target = task.new("target_position", 3)
        target_q = task.new("target_quaternion", 4)
        orientation_weight = task.new("orientation_weight", 1)
        weights = task.new("weights", len(WEIGHTS))
        reference_lengths = task.new("reference_rod_lengths", robot.rod_count)
        tendon_block, self.tendon_scale = tendon_actuation_block(nlp)
        reference_tendons = task.new("reference_tendon_actuation", len(nlp.topology.tendons))
        reference_tip = task.new("reference_tip", 3)
        self.p_allowable = task.new("allowable_stress", len(nlp.topology.rods))
        direction = task.new("compliance_direction", 3)
        self.promotes_tangent = compliance

        reference = ca.DM(robot.reference_rod_lengths())
        chosen: list[Promotion] = []
        self.u = ca.SX(0, 1)
        self.configuration = ca.SX(0, 1)
        if rod_lengths:
            self.u = ca.SX.sym("u", robot.rod_count)
            chosen.append(Promotion("rod_lengths", self.u, np.full(robot.rod_count, LENGTH_SCALE),
                                    {"rod_lengths": reference + LENGTH_SCALE * self.u}, _rod_length_start))
        if configuration:
            modules = len(robot.modules)
            self.configuration = ca.SX.sym("c", 2 * modules)
            beta, phi = self.configuration[0::2], self.configuration[1::2]
            planar = ca.vec(ca.horzcat(beta * ca.cos(phi), beta * ca.sin(phi)).T)
            chosen.append(Promotion("configuration", self.configuration, np.ones(2 * modules),
                                    {"rod_lengths": reference + ca.DM(length_change_matrix(robot)) @ planar},
                                    _configuration_start))
        self.v = ca.SX(0, 1)
        if self.promotes_tendons:
            count, scale = len(nlp.topology.tendons), self.tendon_scale
            self.v = ca.SX.sym("v", count)
            chosen.append(Promotion("tendons", self.v, np.full(count, scale), {tendon_block: scale * self.v},
                                    partial(_tendon_start, scale=scale)))
        if load:
            self.s = ca.SX.sym("s")
            disks = nlp.topology.disk_count
            fixed = task.new("fixed_wrenches", 6, disks)
            unit = task.new("unit_wrenches", 6, disks)
            chosen.append(Promotion("load", self.s, np.array([nlp.scales.force]),
                                    {"disk_wrenches": fixed + nlp.scales.force * self.s * unit}))
            load_value = self.s
        else:
            self.s = ca.SX(0, 1)
            load_value = ca.SX(0)
        chosen += list(promotions)
        if compliance:  # last, so that it cannot shift the unknowns of the other promotions
            self.tangent = ca.SX.sym("t", n)
            chosen.append(Promotion("tangent", self.tangent, np.ones(n)))
        replacements: dict[str, ca.SX] = {}
        self.unknown_slices: dict[str, slice] = {}
        where = n
        for promotion in chosen:
            if promotion.name in self.unknown_slices:
                raise ValueError(f"promotions: two promotions named {promotion.name!r}")
            for block in promotion.replaces:
                if block not in nlp.parameters.blocks:
                    raise ValueError(f"promotion {promotion.name!r}: the statics NLP has no parameter block {block!r}")
                if block in replacements:
                    raise ValueError(f"promotion {promotion.name!r}: parameter block {block!r} is promoted twice")
                replacements[block] = promotion.replaces[block]
            self.unknown_slices[promotion.name] = slice(where, where + promotion.size)
            where += promotion.size
        self.promotions = chosen
        lengths = replacements.get("rod_lengths", nlp.parameters.symbols["rod_lengths"])
        tendon_values = replacements.get(tendon_block, nlp.parameters.symbols[tendon_block])
        self.statics_names = [name for name in nlp.parameters.blocks if name not in replacements]
        self.w = ca.vertcat(nlp.x, *(promotion.unknowns for promotion in chosen))
        self.p = ca.vertcat(nlp.parameters.vector_of(self.statics_names), task.vector)
        self.rod_length_expression = lengths

        def promoted(expression: ca.SX) -> ca.SX:
            return nlp.parameters.substitute(expression, replacements)

        statics = promoted(nlp.g)
        tip_position, tip_quaternion = self._tip()
        length = nlp.scales.length
        rows: list[ca.SX] = []
        self.rows: list[LimitRow] = []
        offset = n
        # ---- strokes: bounds on the rod-length unknowns, or rows of the lengths ----
        names = [rod.name for rod in nlp.topology.rods if rod.kind == "actuation"]
        if rod_lengths:
            for j, name in enumerate(names):
                self.rows.append(LimitRow("stroke", name, n + j, LENGTH_SCALE, on_unknowns=True, actuator=j))
        elif "rod_lengths" in replacements:  # rod lengths set by other unknowns: rows (L - L_ref) / 1 mm
            for j, name in enumerate(names):
                self.rows.append(LimitRow("stroke", name, offset + len(rows), LENGTH_SCALE, actuator=j))
                rows.append((lengths[j] - reference[j]) / LENGTH_SCALE)
        # ---- tendon tensions (or retractions): bounds on their unknowns ----
        if self.promotes_tendons:
            kind: LimitKind = "tension" if tendon_block == "tendon_tensions" else "retraction"
            first = self.unknown_slices["tendons"].start
            for i, tendon in enumerate(nlp.topology.tendons):
                self.rows.append(LimitRow(kind, tendon.name, first + i, self.tendon_scale, on_unknowns=True,
                                          actuator=i))
        # ---- displacement-controlled tendons: their tensions, unknowns of the statics ----
        if nlp.topology.tendon_control == "displacement":
            for i, tendon in enumerate(nlp.topology.tendons):
                self.rows.append(LimitRow("tendon_tension", tendon.name, nlp.variables.index(("tendon_tension", i)).start,
                                          nlp.scales.force, on_unknowns=True, actuator=i))
        # ---- actuator forces ----
        force_scale = nlp.scales.force
        for r, (rod, force) in enumerate(zip(nlp.topology.rods, nlp.base_axial_forces)):
            if rod.kind == "actuation":
                self.rows.append(LimitRow("force", rod.name, offset + len(rows), force_scale, r))
                rows.append(promoted(force) / force_scale)
        # ---- material: the largest normal stress at every node ----
        arc_expressions, stress_expressions = [], []
        for node, (r, flexural_squared, axial, arc, scale) in enumerate(stress_nodes(nlp)):
            name = nlp.topology.rods[r].name
            for sign, is_axial, expression in stress_rows(flexural_squared, axial, self.p_allowable[r], scale):
                self.rows.append(LimitRow("stress", name, offset + len(rows), scale, r, sign, node, axial=is_axial))
                rows.append(promoted(expression))
            arc_expressions.append(arc)
            flexural = ca.sqrt(flexural_squared)
            stress_expressions += [flexural + axial, flexural - axial]
        # ---- tip deflection and distance to target ----
        self.rows.append(LimitRow("deflection", "", offset + len(rows), length**2))
        rows.append(ca.sumsqr(tip_position - reference_tip) / length**2)
        self.rows.append(LimitRow("target_distance", "", offset + len(rows), length**2))
        rows.append(ca.sumsqr(tip_position - target) / length**2)
        if tip_box:
            for axis, name in enumerate("xyz"):
                self.rows.append(LimitRow("tip_box", name, offset + len(rows), length))
                rows.append((tip_position[axis] - target[axis]) / length)
        # ---- the tangent along a tip force, and the compliance ----
        self.compliance_value = ca.SX(0)
        if not compliance:
            self.tangent = ca.SX(0, 1)
        tangent_rows: list[ca.SX] = []
        if compliance:
            wrenches = nlp.parameters.symbols["disk_wrenches"]
            push = ca.SX.zeros(*wrenches.shape)
            push[:3, nlp.topology.disk_count - 1] = nlp.scales.force * direction
            tangent_rows.append(promoted(ca.jtimes(nlp.g, nlp.x, self.tangent)
                                         + ca.jtimes(nlp.g, ca.vec(wrenches), ca.vec(push))))
            p_slice = nlp.disk_pose_slices(nlp.topology.disk_count - 1)[0]
            self.compliance_value = ca.dot(direction, ca.DM(nlp.x_scale[p_slice]) * self.tangent[p_slice]) / (
                nlp.scales.force)
        self.tangent_rows = slice(offset + len(rows), offset + len(rows) + (n if compliance else 0))
        self.g = ca.vertcat(statics, *rows, *tangent_rows)
        self.statics_rows = n

        # ---- objective ----
        relative = quaternion_product(quaternion_conjugate(target_q), tip_quaternion)
        pose = (ca.sumsqr(tip_position - target) + orientation_weight**2 * 4 * ca.sumsqr(relative[1:])) / (
            2 * POSE_SCALE**2)
        energy = promoted(elastic_energy(nlp)) / nlp.scales.moment
        actuation = 0.5 * (ca.sumsqr((lengths - reference_lengths) / LENGTH_SCALE)
                           + ca.sumsqr((tendon_values - reference_tendons) / self.tendon_scale))
        self.f = (weights[0] * pose - weights[1] * load_value + weights[2] * energy
                  + weights[3] * promoted(actuation) + weights[4] * self.compliance_value * nlp.scales.force / length)
        self.node_arc_lengths = ca.Function("node_arc_lengths", [self.w, self.p],
                                            [promoted(ca.vertcat(*arc_expressions))])
        self.node_stresses = ca.Function("node_stresses", [self.w, self.p],
                                         [promoted(ca.vertcat(*stress_expressions))])
        self.tip_pose = ca.Function("tip_pose", [self.w], [tip_position, tip_quaternion])
        self.compliance = ca.Function("compliance", [self.w, self.p], [self.compliance_value])

    # ------------------------------------------------------------------ pieces
    def _tip(self) -> tuple[ca.SX, ca.SX]:
        nlp = self.nlp
        p_slice, q_slice = nlp.disk_pose_slices(nlp.topology.disk_count - 1)
        return (nlp.x[p_slice] * ca.DM(nlp.x_scale[p_slice]), nlp.x[q_slice] * ca.DM(nlp.x_scale[q_slice]))

    # ------------------------------------------------------------------ values
    @property
    def size(self) -> int:
        """Number of unknowns."""
        return int(self.w.numel())

    def limit_rows(self, kind: LimitKind) -> list[LimitRow]:
        """The rows of one kind, in order."""
        return [row for row in self.rows if row.kind == kind]


# the start values of the built-in promotions: module-level functions, so that an OptimisationNLP
# pickles (the optimiser's build cache, rodbot.tasks.optimise)
def _rod_length_start(problem: Problem) -> np.ndarray:
    """The scaled rod-length unknowns of `problem`'s rod lengths."""
    return (problem.rod_lengths - problem.robot.reference_rod_lengths()) / LENGTH_SCALE


def _configuration_start(problem: Problem) -> np.ndarray:
    """The configuration unknowns ``[beta_1, phi_1, ...]`` [rad] of `problem`'s rod lengths."""
    return rod_lengths_to_configuration(problem.robot, problem.rod_lengths).ravel()


def _tendon_start(problem: Problem, scale: float) -> np.ndarray:
    """The scaled tendon unknowns of `problem`'s tendon actuation (one unit is `scale`)."""
    return problem.applied_tendon_actuation / scale


def tendon_actuation_block(nlp: StaticsNLP) -> tuple[str, float]:
    """The parameter block of the tendon actuation and the unit of its promoted unknowns (N or m)."""
    if nlp.topology.tendon_control == "tension":
        return "tendon_tensions", TENSION_SCALE
    return "tendon_retractions", LENGTH_SCALE


def node_states(nlp: StaticsNLP) -> list[_ElementNodes]:
    """Every element's nodes: its start, its collocation points and its end."""
    scheme = nlp.scheme
    d = scheme.degree
    nodes, segment_force, segment_length = nlp.outputs(nlp.x, nlp.p)[:3]
    gravity = nlp.parameters.symbols["gravity"]
    starts: dict[tuple[int, int], ca.SX] = {}
    for r, rod in enumerate(nlp.topology.rods):
        arc = ca.SX(0)
        for k in range(rod.segment_count):
            starts[(r, k)] = arc
            arc = arc + segment_length[nlp.segment_slot(r, k)]
    result = []
    for i, element in enumerate(nlp.elements):
        rod = nlp.topology.rods[element.rod]
        columns = nodes[:, i * (d + 1):(i + 1) * (d + 1)]
        h = 1.0 / element.elements
        tau = (element.element + np.concatenate([scheme.nodes, [1.0]])) * h
        slot = nlp.segment_slot(element.rod, element.segment)
        length = segment_length[slot]
        weight = rod.section.mass_per_length * gravity
        result.append(_ElementNodes(
            element.rod, ca.horzcat(columns, columns @ ca.DM(scheme.end_weights)),
            ca.horzcat(*[segment_force[:, slot] - weight * length * t for t in tau]),
            starts[(element.rod, element.segment)] + length * ca.DM(tau).T, h * length))
    return result


def stress_nodes(nlp: StaticsNLP) -> list[tuple[int, ca.SX, ca.SX, ca.SX, float]]:
    """Per node: rod, (|m_b| r / I)^2 and N / A [Pa^2, Pa], its arc length [m] and the rows' scale [Pa]."""
    out = []
    for nodes in node_states(nlp):
        section = nlp.topology.rods[nodes.rod].section
        allowable = section.material.allowable_normal_stress
        scale = allowable if allowable is not None else section.material.youngs_modulus / 100
        radius = section.diameter / 2
        for j in range(nodes.states.shape[1]):
            state = nodes.states[:, j]
            normal = quaternion_axis(state[QUATERNION], 2)
            moment = state[MOMENT]
            bending_squared = ca.sumsqr(moment - ca.dot(moment, normal) * normal)
            axial = ca.dot(nodes.forces[:, j], normal) / section.area
            flexural_squared = bending_squared * (radius / section.second_moment) ** 2
            out.append((nodes.rod, flexural_squared, axial, nodes.arcs[j], scale))
    return out


def stress_rows(flexural_squared: ca.SX, axial: ca.SX, allowable: ca.SX | float,
                scale: float) -> list[tuple[int, bool, ca.SX]]:
    """The four smooth rows (each <= 0) of one node's material limit: (sign of N, axial row, row).

    For each sign of ``N``: ``((r/I)^2 |m_b|^2 - (sigma -+ N/A)^2) / S^2`` and ``(+-N/A - sigma) / S``
    (the module docstring), with `flexural_squared` [Pa^2], `axial` = N/A [Pa], `allowable` sigma
    [Pa] and `scale` S [Pa].
    """
    out = []
    for sign in (1, -1):
        out.append((sign, False, (flexural_squared - (allowable - sign * axial) ** 2) / scale**2))
        out.append((sign, True, (sign * axial - allowable) / scale))
    return out


@dataclass(frozen=True)
class MaterialRows:
    """The material-limit rows of the statics NLP's own unknowns and parameters (reduced-space IK).

    The same rows as :class:`OptimisationNLP`'s ``stress`` rows, for the rods whose material has an
    allowable stress, with the allowable values as constants: ``function(x, p)`` gives the rows
    (m, 1) (each <= 0 when the limit holds, scaled by the material's allowable), ``jacobian(x, p)``
    their Jacobian by the scaled state x (m, n_x) and by the rod lengths (m, rod_count) [1/m].

    Attributes
    ----------
    function : casadi.Function
    jacobian : casadi.Function
    rods : numpy.ndarray
        Index in ``nlp.topology.rods`` of each row's rod, shape (m,).
    arcs : casadi.Function
        (x, p) -> the arc length [m] of each row's node along its rod, shape (m, 1).
    """

    function: ca.Function
    jacobian: ca.Function
    rods: np.ndarray
    arcs: ca.Function

    @property
    def count(self) -> int:
        """Number of rows."""
        return int(self.rods.size)


def material_rows(nlp: StaticsNLP) -> MaterialRows | None:
    """The material-limit rows of `nlp` (None if no rod's material has an allowable stress)."""
    rows, rods, arcs = [], [], []
    for r, flexural_squared, axial, arc, scale in stress_nodes(nlp):
        allowable = nlp.topology.rods[r].section.material.allowable_normal_stress
        if allowable is None:
            continue
        for _, _, expression in stress_rows(flexural_squared, axial, allowable, scale):
            rows.append(expression)
            rods.append(r)
            arcs.append(arc)
    if not rows:
        return None
    values = ca.vertcat(*rows)
    lengths = nlp.parameters.symbols["rod_lengths"]
    return MaterialRows(ca.Function("material_rows", [nlp.x, nlp.p], [values]),
                        ca.Function("material_rows_jacobian", [nlp.x, nlp.p],
                                    [ca.jacobian(values, nlp.x), ca.jacobian(values, lengths)]),
                        np.array(rods), ca.Function("material_arcs", [nlp.x, nlp.p], [ca.vertcat(*arcs)]))


def elastic_energy(nlp: StaticsNLP) -> ca.SX:
    """Elastic energy of every rod [J]: Gauss quadrature of the strain energy per length."""
    _, gauss = np.polynomial.legendre.leggauss(nlp.scheme.degree)
    energy = ca.SX(0)
    for nodes in node_states(nlp):
        rod = nlp.topology.rods[nodes.rod]
        for j in range(1, nlp.scheme.degree + 1):
            rotation = quaternion_to_matrix(nodes.states[QUATERNION, j])
            local_m = rotation.T @ nodes.states[MOMENT, j]
            local_n = rotation.T @ nodes.forces[:, j]
            density = 0.5 * (ca.dot(local_m, ca.DM(rod.compliance_bt) * local_m)
                             + ca.dot(local_n, ca.DM(rod.compliance_se) * local_n))
            energy = energy + 0.5 * gauss[j - 1] * nodes.length * density
    return energy
