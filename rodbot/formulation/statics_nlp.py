"""The collocation NLP of a robot's statics, built once per topology and discretisation.

Every rod segment between consecutive disks is discretised by Gauss-Legendre
collocation (see :mod:`rodbot.formulation.collocation`); disk equilibria and
the rod-through-disk conditions (the paper's Eq. 10) are equality constraints.
Actuation and loads are NLP parameters, so one symbolic NLP serves every solve.

With friction (docs/friction.md) the axial balance of a sliding rod at a disk
becomes Coulomb's law as a relaxed complementarity system.

Decision variables are scaled to order one: positions by the robot length
``L``, forces by ``F = EI / L^2`` of the stiffest rod and moments by ``F L``.
Constraints are scaled the same way (geometry by L, force balances by F,
moment balances by F L).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import Literal

import casadi as ca
import numpy as np

from rodbot.formulation.build_cache import DeferredFunction
from rodbot.formulation.collocation import CollocationScheme, gauss_legendre
from rodbot.formulation.dense_evaluation import DenseEvaluator
from rodbot.formulation.symbols import ParameterRegistry, VariableRegistry
from rodbot.model.quaternion import (quaternion_axis, quaternion_conjugate, quaternion_product,
                                     quaternion_to_matrix, twist_quaternion)
from rodbot.description.problem import DEFAULT_SLIDING_CROSSING, SlidingCrossingLaw
from rodbot.description.robot import TendonDiskForce
from rodbot.model.rod import MOMENT, POSITION, QUATERNION, STATE_SIZE, rod_rhs, strain_energy_density, strain_rhs
from rodbot.model.scales import Scales
from rodbot.model.tendon import chord_pull, composite_strain_residual, material_length, slack_tension
from rodbot.model.topology import RodPath, Topology


@dataclass(frozen=True)
class ElementNodes:
    """Where one collocation element sits: its rod, segment and position in the segment."""

    rod: int
    segment: int
    element: int
    elements: int


@dataclass(frozen=True)
class FrictionCrossing:
    """A sliding crossing with a friction law: rod, crossing index along the rod, disk.

    A tendon's crossing (per-disk tendon model) has ``rod = -1`` and the
    tendon's index in ``tendon``; its crossing index counts the tendon's disks.
    """

    rod: int
    crossing: int
    disk: int
    tendon: int = -1

    @property
    def key(self) -> tuple:
        """Key of its equation blocks: (rod, crossing), or ("tendon", tendon, crossing)."""
        return (self.rod, self.crossing) if self.tendon < 0 else ("tendon", self.tendon, self.crossing)


# Slip unknowns are scaled by a millimetre, the size of the slips of a bending module.
SLIP_SCALE = 1e-3  # m
# Relaxation of a displacement-controlled tendon's slack law, in scaled forces squared:
# tension (tension - stretch force) = TENDON_RELAXATION F^2.
TENDON_RELAXATION = 1e-10


def fischer_burmeister(a: ca.SX, b: ca.SX, relaxation: ca.SX) -> ca.SX:
    """Smoothed Fischer-Burmeister function: zero iff a > 0, b > 0 and a b = relaxation."""
    return a + b - ca.sqrt(a**2 + b**2 + 2 * relaxation)


# parameter blocks whose Jacobians (StaticsNLP.block_jacobian) are built with the NLP and cached:
# what sensitivities, IK and stability differentiate by
PREBUILT_BLOCKS = ("rod_lengths", "disk_wrenches", "tendon_tensions", "tendon_retractions")

# (stage, fraction done in [0, 1]) -> None
BuildProgress = Callable[[str, float], None]

EquationKind = Literal["unit_quaternion", "force_balance", "moment_balance", "start_torsion", "position",
                       "orientation", "axial_force", "axial_moment", "friction", "slip", "slip_ahead", "slip_back",
                       "continuity", "collocation", "tendon_strain", "tendon_slack"]


@dataclass(frozen=True)
class EquationBlock:
    """A block of the scaled equations: its readable name, kind, structured key and rows of g."""

    name: str
    kind: EquationKind
    key: tuple
    rows: slice


@dataclass(frozen=True)
class RodCrossing:
    """A rod at a disk: the index into the crossing table of the NLP outputs."""

    rod: int
    index: int
    disk: int


class StaticsNLP:
    """Symbolic statics NLP of a topology.

    Parameters
    ----------
    topology : Topology
        Rods, disks and discretisation.
    degree : int
        Collocation points per element.
    friction : bool
        Whether sliding crossings obey the friction law (otherwise the disk
        exerts no axial force on a sliding rod beyond the configurational one).
    sliding_crossing : {"plain", "energy_consistent"}
        The axial balance at a sliding crossing: continuity of the rod's axial
        force (``"plain"``), or of its Hamiltonian density ``n_b . e3 + W``,
        so that the axial force jumps by minus the jump of the strain energy
        density W (``"energy_consistent"``, docs/model.md). With friction,
        the friction force is what remains of the axial jump beyond that.
    tendon_disk_force : {"resultant", "disk_plane"}
        Per-disk tendon model: what a disk a tendon passes takes of its pull,
        the resultant of its two segments or its component in the disk's
        plane (``Problem.tendon_disk_force``).
    progress : callable, optional
        Called as ``progress(stage, fraction)`` while the equations are built
        (large robots take a while).

    Attributes
    ----------
    variables : VariableRegistry
        The decision-variable blocks, looked up by key: ``("disk_position", d)``,
        ``("disk_quaternion", d)``, ``("segment_force", rod, k)``,
        ``("crossing_moment", rod, k)``, ``("twist", rod, k)``,
        ``("crossing_arc", rod, k)``, ``("node", rod, k, e, j)`` and, per
        friction crossing c, ``("friction_sign", c)``, ``("slip_ahead", c)``,
        ``("slip_back", c)``; per tendon i under displacement control
        ``("tendon_tension", i)``; in the continuous tendon model, at every
        collocation point of a backbone segment carrying tendons,
        ``("tendon_strain", rod, k, e, j)`` (u, v).
    parameters : ParameterRegistry
        The parameter blocks (SI): ``rod_lengths``, ``gravity``,
        ``disk_wrenches`` (6, disks), ``disk_masses`` and, per friction
        crossing, ``friction_coefficients``, ``clamping_forces``,
        ``contact_factors``, ``slip_references``, and ``relaxation`` (1);
        per tendon ``tendon_tensions`` [N] (tension control) or
        ``tendon_retractions`` [m] (displacement control).
    x : casadi.SX
        Scaled decision variables, shape (n_x, 1).
    p : casadi.SX
        All parameters, flat, in the registry's order.
    g : casadi.SX
        Scaled equality constraints, shape (n_x, 1) (the system is square).
    friction_unknowns : numpy.ndarray
        Indices in :attr:`x` of the friction law's sign, slip ahead and slip
        back, shape (3, len(friction_crossings)).
    slips : casadi.Function
        (x, p) -> slip of every friction crossing [m], shape (len(friction_crossings), 1).
    outputs : casadi.Function
        (x, p) -> physical quantities used to assemble results
        (element nodes, segment forces and lengths, crossing reactions, and per
        friction crossing [friction force, normal force, slip, sign], and per
        tendon [tension, path length] as ``tendons``, shape (2, tendons)).
    base_axial_forces : list of casadi.SX
        Per rod, n(0) . tangent(0) [N] (tension positive), for force limits.
    """

    def __init__(self, topology: Topology, degree: int, friction: bool = False,
                 progress: BuildProgress | None = None,
                 sliding_crossing: SlidingCrossingLaw = DEFAULT_SLIDING_CROSSING,
                 tendon_disk_force: TendonDiskForce = "resultant") -> None:
        self.topology = topology
        self.friction = friction
        self.sliding_crossing = sliding_crossing
        self.tendon_disk_force = tendon_disk_force
        # friction along tendons at the holes they pass: the per-disk model only (docs/tendons.md)
        self.tendon_friction = friction and topology.tendon_model == "per_disk" and bool(topology.tendons)
        self.friction_crossings: list[FrictionCrossing] = []
        self._friction_outputs: list[ca.SX] = []
        self._friction_unknowns: list[list[int]] = []  # per crossing: x indices of sign, ahead, back
        self.scheme: CollocationScheme = gauss_legendre(degree)
        self.scales = Scales.of(topology)
        self.variables = VariableRegistry()
        self.parameters = ParameterRegistry()
        self._equations: list[ca.SX] = []
        self._equation_rows = 0
        self.equations: list[EquationBlock] = []
        self.elements: list[ElementNodes] = []
        self.crossings: list[RodCrossing] = []
        self._element_nodes: list[ca.SX] = []
        self._segment_force: list[ca.SX] = []
        self._segment_length: list[ca.SX] = []
        self._crossing_force: list[ca.SX] = []
        self._crossing_moment: list[ca.SX] = []
        self.base_axial_forces: list[ca.SX] = []  # per rod: n(0) . tangent(0), tension positive
        self._segment_index: dict[tuple[int, int], int] = {}
        self._progress = progress
        # per tendon and segment (between consecutive disks): tension [N] and path length [m]; the first
        # segment's tension is a parameter, or an unknown under displacement control
        self._tendon_tension: list[list[ca.SX]] = []
        self._tendon_length: list[list[ca.SX]] = []
        self._build()

    # build-time intermediates, left out when the NLP is pickled (the build cache): once x, p, g
    # and the functions exist, nothing reads them
    _BUILD_ONLY = ("_block_evaluators", "_outputs_evaluator", "_force_evaluator", "_equations", "_element_nodes", "_segment_force", "_segment_length", "_crossing_force",
                   "_crossing_moment", "_disk_positions", "_disk_quaternions", "_disk_force", "_disk_moment",
                   "_friction_outputs", "_tendon_tension", "_tendon_length", "_progress")

    # large functions a solve may not need, stored serialised and read back on first use (the cache's
    # load time is CasADi deserialising about a microsecond per instruction)
    _DEFERRED = ("parameter_jacobian",)

    def __getstate__(self) -> dict:
        """The NLP without its build-time intermediates (for :mod:`rodbot.formulation.build_cache`).

        The equations :attr:`g` travel as :attr:`residual_function` only (the
        solver's residual, stored once, last in the cache entry's stream and read
        on first use: a solver with the compiled residual never reads it); they
        are expanded again on first use. The functions of ``_DEFERRED`` travel as
        CasADi's serialised text, deserialised when first used.
        """
        residual = self.__dict__.get("_residual_deferred") or DeferredFunction(self.residual_function)
        state = {k: v for k, v in self.__dict__.items()
                 if k not in self._BUILD_ONLY and k not in ("g", "residual_function") and k not in self._DEFERRED}
        state["_residual_deferred"] = residual
        deferred = dict(self.__dict__.get("_deferred", {}))
        deferred.update({name: self.__dict__[name].serialize() for name in self._DEFERRED if name in self.__dict__})
        state["_deferred"] = deferred
        return state

    def _stored(self, name: str) -> ca.Function | None:
        """The deferred function `name` of an NLP read back from the build cache, or None if it has none."""
        text = self.__dict__.get("_deferred", {}).pop(name, None)
        return None if text is None else ca.Function.deserialize(text)

    def __getattr__(self, name: str) -> ca.SX:
        """:attr:`g` of an NLP read back without it: the residual function applied to :attr:`x` and :attr:`p`."""
        if name != "g" or not ({"residual_function", "_residual_deferred"} & self.__dict__.keys()):
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        self.g = self.residual_function(self.x, self.p)
        return self.g

    # ------------------------------------------------------------------ parameters
    def _build_parameters(self) -> None:
        robot, parameters = self.topology.robot, self.parameters
        disks = self.topology.disk_count
        self.p_rod_lengths = parameters.new("rod_lengths", robot.rod_count)
        self.p_gravity = parameters.new("gravity", 3)
        self.p_wrenches = parameters.new("disk_wrenches", 6, disks)
        self.p_disk_masses = parameters.new("disk_masses", disks)
        crossings = sum(rod.segment_count - 1 for rod in self.topology.rods if rod.sliding) if self.friction else 0
        crossings += sum(len(t.disks) - 2 for t in self.topology.tendons) if self.tendon_friction else 0
        self.p_friction_coefficients = parameters.new("friction_coefficients", crossings)
        self.p_clamping_forces = parameters.new("clamping_forces", crossings)
        self.p_contact_factors = parameters.new("contact_factors", crossings)
        self.p_slip_references = parameters.new("slip_references", crossings)
        self.p_relaxation = parameters.new("relaxation", 1 if self.friction else 0)
        # springs at their anchors (the paper's Eqs. 11-14): per actuation rod a tension, per disk it passes an anchor
        chains = [rod for rod in self.topology.rods if rod.kind == "actuation"] if self.friction else []
        self.p_spring_tensions = parameters.new("spring_tensions", len(chains))
        self.p_spring_anchors = parameters.new("spring_anchors", 3, sum(len(rod.disks) for rod in chains))
        tendons, control = len(self.topology.tendons), self.topology.tendon_control
        self.p_tendon_tensions = parameters.new("tendon_tensions", tendons if control == "tension" else 0)
        self.p_tendon_retractions = parameters.new("tendon_retractions", tendons if control == "displacement" else 0)
        self.p = parameters.vector

    # ------------------------------------------------------------------ helpers
    def _equation(self, kind: EquationKind, key: tuple, name: str, residual: ca.SX,
                  scale: float | np.ndarray) -> None:
        """Add the equations ``residual / scale = 0`` (scale: per entry, or one for all)."""
        rows = residual.numel()
        self._equations.append(residual / ca.DM(scale))
        self.equations.append(EquationBlock(name, kind, key, slice(self._equation_rows, self._equation_rows + rows)))
        self._equation_rows += rows

    def _disk_pose(self, disk: int) -> tuple[ca.SX, ca.SX]:
        return self._disk_positions[disk], self._disk_quaternions[disk]

    # ------------------------------------------------------------------ build
    def _build(self) -> None:
        self._build_parameters()
        scales = self.scales
        disks = self.topology.disk_count

        # ---- decision variables: disk poses (the base, disk 0, is the fixed world frame) ----
        self._disk_positions: list[ca.SX] = [ca.SX.zeros(3)]
        self._disk_quaternions: list[ca.SX] = [ca.SX(ca.vertcat(1, 0, 0, 0))]
        for d in range(1, disks):
            self._disk_positions.append(self.variables.new(("disk_position", d), f"disk{d}.p", scales.length, 3))
            self._disk_quaternions.append(self.variables.new(("disk_quaternion", d), f"disk{d}.q", 1.0, 4))
        # what each rod applies to each disk: force and moment about the disk centre
        self._disk_force = [ca.SX.zeros(3) for _ in range(disks)]
        self._disk_moment = [ca.SX.zeros(3) for _ in range(disks)]
        self._build_tendon_tensions()

        for r, rod in enumerate(self.topology.rods):
            if self._progress is not None:
                self._progress("equations", r / len(self.topology.rods))
            self._build_rod(r, rod)
        self._build_tendons()
        if self.friction:
            self._build_springs()

        # ---- disk equilibria ----
        for d in range(1, disks):
            position, quaternion = self._disk_pose(d)
            weight = self.p_disk_masses[d] * self.p_gravity
            force = self._disk_force[d] + self.p_wrenches[:3, d] + weight
            moment = self._disk_moment[d] + self.p_wrenches[3:, d]
            self._equation("unit_quaternion", (d,), f"disk{d}.unit_quaternion", ca.dot(quaternion, quaternion) - 1,
                           1.0)
            self._equation("force_balance", (d,), f"disk{d}.force_balance", force, scales.force)
            self._equation("moment_balance", (d,), f"disk{d}.moment_balance", moment, scales.moment)

        self.x = self.variables.vector
        self.x_scale = self.variables.scale
        self.g = ca.vertcat(*self._equations)
        if self.g.numel() != self.x.numel():
            raise AssertionError(f"statics NLP is not square: {self.x.numel()} variables, "
                                 f"{self.g.numel()} equations")
        # the relaxed law's unknowns and the slips, for starting points (initial_guess.friction_start)
        self.friction_unknowns = np.array(self._friction_unknowns, dtype=int).reshape(-1, 3).T
        self.slips = ca.Function("slips", [self.x, self.p],
                                 [ca.vertcat(ca.SX(0, 1), *(out[2] for out in self._friction_outputs))])
        self.outputs = ca.Function(
            "outputs", [self.x, self.p],
            [ca.horzcat(*self._element_nodes), ca.horzcat(*self._segment_force),
             ca.vertcat(*self._segment_length), ca.horzcat(*self._crossing_force),
             ca.horzcat(*self._crossing_moment), ca.horzcat(ca.SX(4, 0), *self._friction_outputs),
             ca.horzcat(ca.SX(2, 0), *(ca.vertcat(t[0], sum(l)) for t, l in zip(self._tendon_tension,
                                                                                 self._tendon_length))),
             ca.horzcat(ca.SX(2, 0), *(ca.vertcat(t, l) for ts, ls in zip(self._tendon_tension, self._tendon_length)
                                      for t, l in zip(ts, ls)))],
            ["x", "p"], ["nodes", "segment_force", "segment_length", "crossing_force", "crossing_moment",
                         "friction", "tendons", "tendon_segments"])

    def _held_state(self, r: int, rod: RodPath, k: int, twist_free: bool) -> ca.SX:
        """State of `rod` where disk ``rod.disks[k]`` holds it, with a new unknown moment.

        The rod sits at its hole, perpendicular to the disk (the paper's Eq. 10);
        with a free twist its orientation is the disk's turned by an unknown angle
        about the disk normal. Only the twist angle and the moment are new
        unknowns: a minimal state at every crossing keeps the fronts of the KKT
        factorisation small.
        """
        disk_p, disk_q = self._disk_pose(rod.disks[k])
        position = disk_p + quaternion_to_matrix(disk_q) @ ca.DM(rod.holes[:, k])
        quaternion = disk_q
        if twist_free:
            twist = self.variables.new(("twist", r, k), f"{rod.name}.seg{k}.twist", 1.0, 1)
            quaternion = quaternion_product(disk_q, twist_quaternion(twist))
        moment = self.variables.new(("crossing_moment", r, k), f"{rod.name}.seg{k}.m", self.scales.moment, 3)
        return ca.vertcat(position, quaternion, moment)

    def _match(self, key: tuple, name: str, state: ca.SX, held: ca.SX) -> None:
        """The rod's collocated state reaches the held pose: position (3) and orientation (3)."""
        self._equation("position", key, f"{name}.position", state[POSITION] - held[POSITION], self.scales.length)
        relative = quaternion_product(quaternion_conjugate(held[QUATERNION]), state[QUATERNION])
        self._equation("orientation", key, f"{name}.orientation", relative[1:], 1.0)

    def _build_rod(self, r: int, rod: RodPath) -> None:
        scales, scheme = self.scales, self.scheme
        d = scheme.degree
        rhs = rod_rhs()
        weight_per_length = rod.section.mass_per_length * self.p_gravity  # f of Eq. 2 [N/m]
        compliance_bt, compliance_se = ca.DM(rod.compliance_bt), ca.DM(rod.compliance_se)

        # ---- arc length of the rod at each crossed disk ----
        # A sliding rod crosses its intermediate disks at unknown arc lengths; its total
        # length is the actuation. Using the crossing arc lengths (not the segment lengths)
        # as unknowns keeps every equation local to one segment: a constraint summing all
        # segment lengths would couple the whole rod and fill the KKT factorisation.
        if rod.sliding:
            assert rod.actuation_index is not None
            crossing_arc = [ca.SX(0.0)]
            crossing_arc += [self.variables.new(("crossing_arc", r, k), f"{rod.name}.seg{k}.s0", scales.length, 1)
                             for k in range(1, rod.segment_count)]
            crossing_arc.append(self.p_rod_lengths[rod.actuation_index])
        else:
            crossing_arc = [ca.SX(a) for a in np.concatenate([[0.0], np.cumsum(rod.reference_lengths)])]

        # ---- rod start: at its hole, perpendicular to the disk, twist free or clamped ----
        state = self._held_state(r, rod, 0, rod.start_twist == "free")
        if rod.start_twist == "free":  # torsion-free: no moment about the rod axis (Table 2: m_z = 0)
            self._equation("start_torsion", (r,), f"{rod.name}.start_torsion",
                           ca.dot(state[MOMENT], quaternion_axis(state[QUATERNION], 2)), scales.moment)

        force_end = moment_end = ca.SX.zeros(3)  # nothing acts before the rod's start
        for k in range(rod.segment_count):
            force_start = self.variables.new(("segment_force", r, k), f"{rod.name}.seg{k}.n", scales.force, 3)
            length = crossing_arc[k + 1] - crossing_arc[k]
            self._segment_index[(r, k)] = len(self._segment_force)
            self._segment_force.append(force_start)
            if k == 0:
                self.base_axial_forces.append(ca.dot(force_start, quaternion_axis(state[QUATERNION], 2)))
            self._segment_length.append(length)

            if k > 0:
                # ---- crossing of an intermediate disk (Eq. 10 and the jump conditions) ----
                name = f"{rod.name}.disk{rod.disks[k]}"
                held = self._held_state(r, rod, k, rod.sliding)
                self._match((r, k), name, state, held)
                if rod.sliding:
                    # the disk pushes sideways and bends the rod; it does not twist it, and along
                    # the rod it pulls only by friction
                    normal = quaternion_axis(held[QUATERNION], 2)
                    push = force_start - force_end  # what the rod applies to the disk
                    # configurational force: the jump of the strain energy density (zero when plain)
                    sleeve = self._sleeve_force(held[QUATERNION], (force_end, moment_end),
                                                (force_start, held[MOMENT]), compliance_bt, compliance_se)
                    if self.friction:
                        beyond = crossing_arc[-1] - crossing_arc[k]  # rod material between disk and rod end
                        self._friction_law(name, FrictionCrossing(r, k, rod.disks[k]), normal, push, beyond, sleeve)
                    else:
                        self._equation("axial_force", (r, k), f"{name}.axial_force",
                                       ca.dot(normal, push) + sleeve, scales.force)
                    self._equation("axial_moment", (r, k), f"{name}.axial_moment",
                                   ca.dot(normal, held[MOMENT] - moment_end), scales.moment)
                state = held
            self._add_disk_action(r, rod.disks[k], state[POSITION], force_start, state[MOMENT],
                                  force_end, moment_end)

            # ---- collocation of each element of the segment ----
            carried = self._carried_tendons(rod, k)
            elements = rod.elements[k]
            h = 1.0 / elements
            for e in range(elements):
                if e > 0:
                    start = self.variables.new(("node", r, k, e, 0), f"{rod.name}.seg{k}.el{e}.x0", scales.state(),
                                               STATE_SIZE)
                    self._equation("continuity", (r, k, e), f"{rod.name}.seg{k}.el{e}.continuity", start - state,
                                   scales.state())
                    state = start
                collocation = [self.variables.new(("node", r, k, e, j), f"{rod.name}.seg{k}.el{e}.x{j}",
                                                  scales.state(), STATE_SIZE) for j in range(1, d + 1)]
                nodes = ca.horzcat(state, *collocation)
                for j in range(1, d + 1):
                    tau = (e + scheme.nodes[j]) * h
                    force = force_start - weight_per_length * length * tau
                    slope = nodes @ ca.DM(scheme.derivative[j - 1])
                    if carried:
                        dx = self._tendon_loaded_rhs((r, k, e, j), rod, carried, nodes[:, j], force, length,
                                                     tau, h * scheme.weights[j - 1])
                    else:
                        dx = rhs(nodes[:, j], force, length, compliance_bt, compliance_se)
                    self._equation("collocation", (r, k, e, j), f"{rod.name}.seg{k}.el{e}.collocation{j}",
                                   slope - h * dx, scales.state())
                self.elements.append(ElementNodes(r, k, e, elements))
                self._element_nodes.append(nodes)
                state = nodes @ ca.DM(scheme.end_weights)
            force_end = force_start - weight_per_length * length
            moment_end = state[MOMENT]

        # ---- clamp at the last disk: position and full orientation ----
        last = rod.segment_count
        disk_p, disk_q = self._disk_pose(rod.disks[last])
        clamp = ca.vertcat(disk_p + quaternion_to_matrix(disk_q) @ ca.DM(rod.holes[:, last]), disk_q)
        self._match((r, last), f"{rod.name}.end", state, clamp)
        self._add_disk_action(r, rod.disks[last], state[POSITION], ca.SX.zeros(3), ca.SX.zeros(3),
                              force_end, moment_end)

    # ------------------------------------------------------------------ tendons
    def _build_tendon_tensions(self) -> None:
        """Each tendon's tension per segment.

        The first segment's is the given one, or an unknown that the tendon's
        length decides (displacement control). Without friction the tension is
        the same along the tendon; with friction every further segment's is an
        unknown that the friction law at the hole before it decides.
        """
        for i, tendon in enumerate(self.topology.tendons):
            if self.topology.tendon_control == "tension":
                first = self.p_tendon_tensions[i]
            else:
                first = self.variables.new(("tendon_tension", i), f"{tendon.name}.tension", self.scales.force, 1)
            segments = len(tendon.disks) - 1
            self._tendon_tension.append([first] + [
                self.variables.new(("tendon_segment_tension", i, k), f"{tendon.name}.seg{k}.tension",
                                   self.scales.force, 1) if self.tendon_friction else first
                for k in range(1, segments)])
            self._tendon_length.append([ca.SX(0.0)] * segments)

    def _carried_tendons(self, rod: RodPath, k: int) -> list[tuple[int, np.ndarray, np.ndarray]]:
        """Tendons loading segment `k` of `rod` along its length (continuous model, backbone only)."""
        if self.topology.tendon_model != "continuous" or rod.kind != "backbone":
            return []
        return self.topology.tendons_over(rod.disks[k], rod.disks[k + 1])

    def _tendon_loaded_rhs(self, key: tuple, rod: RodPath, carried: list[tuple[int, np.ndarray, np.ndarray]],
                           state: ca.SX, force: ca.SX, length: ca.SX, tau: float, weight: float) -> ca.SX:
        """d x / d tau of a backbone segment carrying tendons, at collocation point `key` = (rod, k, e, j).

        The state holds the composite moment and `force` is the composite force
        (:mod:`rodbot.model.tendon`); the strains are new unknowns with the
        implicit constitutive law as equations. Each carried tendon's path
        length gains this point's quadrature share (`weight` of the segment).
        """
        r, k, e, j = key
        inverse_length = 1.0 / self.scales.length
        strain = self.variables.new(("tendon_strain", *key), f"{rod.name}.seg{k}.el{e}.strain{j}",
                                    np.r_[[inverse_length] * 3, [1.0] * 3], 6)
        start = np.column_stack([hole for _, hole, _ in carried])
        end = np.column_stack([hole for _, _, hole in carried])
        offsets = ca.DM((1.0 - tau) * start + tau * end)
        slopes = ca.DM(end - start) / length
        tensions = ca.vertcat(*(self._tendon_tension[i][k] for i, _, _ in carried))
        residual, stretch = composite_strain_residual(len(carried))(
            state, force, strain, offsets, slopes, tensions, ca.DM(rod.compliance_bt), ca.DM(rod.compliance_se))
        self._equation("tendon_strain", key, f"{rod.name}.seg{k}.el{e}.strain{j}", residual,
                       np.r_[[inverse_length] * 3, [1.0] * 3])
        for (i, _, _), share in zip(carried, ca.vertsplit(stretch)):
            self._tendon_length[i][k] = self._tendon_length[i][k] + weight * length * share
        return strain_rhs()(state, force, strain, length)

    def _build_tendons(self) -> None:
        """Per-disk tendon forces on the disks, their friction, and each displacement-controlled tendon's slack law.

        In the per-disk model a tendon runs straight from hole to hole; each
        disk it passes gets the pull of its segment toward the next disk and
        of its segment toward the previous one, its end disk only the latter.
        With friction, the hole holds the tendon along the bisector of its two
        segments with the friction law of a sliding rod (:meth:`_friction_law`).
        """
        topology, pull = self.topology, chord_pull()
        for i, tendon in enumerate(topology.tendons):
            tensions = self._tendon_tension[i]
            stiffness = tendon.axial_stiffness
            if topology.tendon_model == "per_disk":
                holes = []
                for k, d in enumerate(tendon.disks):
                    position, quaternion = self._disk_pose(d)
                    holes.append(position + quaternion_to_matrix(quaternion) @ ca.DM(tendon.holes[:, k]))
                # unit direction of every segment, toward the tendon's end, and its length
                units, chords = zip(*(pull(holes[k], holes[k + 1], 1.0) for k in range(len(holes) - 1)))
                self._tendon_length[i] = list(chords)
                last = len(chords)
                for k in range(1, len(tendon.disks)):
                    d = tendon.disks[k]
                    pulled = -tensions[k - 1] * units[k - 1]  # the segment toward the previous disk
                    if k < last:
                        pulled = pulled + tensions[k] * units[k]
                        if self.tendon_disk_force == "disk_plane":  # the disk takes none along its normal
                            normal = quaternion_axis(self._disk_pose(d)[1], 2)
                            pulled = pulled - ca.dot(normal, pulled) * normal
                    self._disk_force[d] = self._disk_force[d] + pulled
                    self._disk_moment[d] = self._disk_moment[d] + ca.cross(holes[k] - self._disk_positions[d], pulled)
                    if k < last and self.tendon_friction:
                        along = units[k - 1] + units[k]
                        beyond = material_length(chords[k:], tensions[k:], stiffness)
                        self._friction_law(f"{tendon.name}.disk{d}", FrictionCrossing(-1, k, d, i),
                                           along / ca.norm_2(along), pulled, beyond)
            if topology.tendon_control == "displacement":
                free = tendon.reference_length - self.p_tendon_retractions[i]
                material = material_length(self._tendon_length[i], tensions, stiffness)
                a, b = slack_tension(tensions[0], material, free, stiffness)
                force = self.scales.force
                self._equation("tendon_slack", (i,), f"{tendon.name}.slack",
                               fischer_burmeister(a / force, b / force, ca.SX(TENDON_RELAXATION)), 1.0)

    def _build_springs(self) -> None:
        """The winding ropes' springs at their anchors (the paper's Eqs. 11-14; docs/friction.md).

        Along actuation rod i a spring of tension ``spring_tensions[i]`` spans
        each pair of consecutive disks the rod passes, from anchor B on one to
        anchor B on the next (anchors in the disk frames: ``spring_anchors``,
        one column per rod and disk, in rod order). A disk is pulled at B
        toward the previous disk's anchor (F+) and toward the next one's
        (F-, none at the rod's end disk), with the moments of those pulls
        about the disk centre. The base disk is fixed, so its pulls are not
        needed. A tension of zero (the folded form) adds nothing.
        """
        pull, column, chain = chord_pull(), 0, 0
        for rod in self.topology.rods:
            if rod.kind != "actuation":
                continue
            tension = self.p_spring_tensions[chain]
            anchors = []
            for k, d in enumerate(rod.disks):
                position, quaternion = self._disk_pose(d)
                anchors.append(position + quaternion_to_matrix(quaternion) @ self.p_spring_anchors[:, column + k])
            for k in range(1, len(rod.disks)):
                force = pull(anchors[k], anchors[k - 1], tension)[0]
                if k + 1 < len(rod.disks):
                    force = force + pull(anchors[k], anchors[k + 1], tension)[0]
                d = rod.disks[k]
                self._disk_force[d] = self._disk_force[d] + force
                self._disk_moment[d] = self._disk_moment[d] + ca.cross(anchors[k] - self._disk_positions[d], force)
            column += len(rod.disks)
            chain += 1

    def _sleeve_force(self, quaternion: ca.SX, before: tuple[ca.SX, ca.SX], after: tuple[ca.SX, ca.SX],
                      compliance_bt: ca.DM, compliance_se: ca.DM) -> ca.SX | float:
        """W(after) - W(before) [N] at a sliding crossing with the energy-consistent law, else 0.

        `before` and `after` are the rod's (force, moment) [N, N m] just before
        and after the disk, `quaternion` its orientation there. Stationarity of
        the energy in the crossing's arc length makes ``t . [n] + [W] = 0``: the
        sleeve's configurational (Eshelby-like) force (docs/model.md).
        """
        if self.sliding_crossing == "plain":
            return 0.0
        energy = strain_energy_density()
        return (energy(quaternion, *after, compliance_bt, compliance_se)
                - energy(quaternion, *before, compliance_bt, compliance_se))

    def _friction_law(self, name: str, crossing: FrictionCrossing, normal: ca.SX, push: ca.SX,
                      beyond: ca.SX, sleeve: ca.SX | float = 0.0) -> None:
        """Coulomb friction at a sliding crossing as a relaxed complementarity system.

        The disk pulls the rod along its axis with ``friction = -normal . push``
        beyond the configurational force: ``friction = -(normal . push + sleeve)``
        (`sleeve` from :meth:`_sleeve_force`).
        The slip is how much more rod lies between the disk and the rod's end
        than in the reference state (positive: the rod slid toward its end).
        With slip = ahead - back and a sign variable s, the law
        ``friction = -mu N s`` with ``ahead (1 - s) = back (1 + s) = relaxation``
        (ahead, back > 0, |s| < 1, by Fischer-Burmeister) is Coulomb's law
        smoothed: s -> +1 while the rod slips toward its end, -1 toward its
        start, and |s| < 1 with vanishing slip while it sticks. One variable
        per inequality keeps Newton's steps well defined in both regimes.
        """
        c = len(self.friction_crossings)
        self.friction_crossings.append(crossing)
        scales = self.scales
        axial = ca.dot(normal, push)
        lateral = push - axial * normal
        # smooth |lateral| (a tiny floor keeps its derivative finite when the rod runs straight)
        contact = ca.sqrt(ca.sumsqr(lateral) + (1e-9 * scales.force) ** 2)
        normal_force = self.p_contact_factors[c] * contact + self.p_clamping_forces[c]
        friction = -(axial + sleeve)
        slip = beyond - self.p_slip_references[c]
        parts = ("friction_sign", "slip_ahead", "slip_back")
        sign, ahead, back = (self.variables.new((part, c), f"{name}.{part}", scale, 1)
                             for part, scale in zip(parts, (1.0, SLIP_SCALE, SLIP_SCALE)))
        self._friction_unknowns.append([self.variables.index((part, c)).start for part in parts])
        relaxation = self.p_relaxation[0] / SLIP_SCALE  # in scaled units: ahead (1 - s) = relaxation
        key = crossing.key
        self._equation("friction", key, f"{name}.friction",
                       friction + self.p_friction_coefficients[c] * normal_force * sign, scales.force)
        self._equation("slip", key, f"{name}.slip", slip - (ahead - back), SLIP_SCALE)
        self._equation("slip_ahead", key, f"{name}.slip_ahead",
                       fischer_burmeister(ahead / SLIP_SCALE, 1 - sign, relaxation), 1.0)
        self._equation("slip_back", key, f"{name}.slip_back",
                       fischer_burmeister(back / SLIP_SCALE, 1 + sign, relaxation), 1.0)
        self._friction_outputs.append(ca.vertcat(friction, normal_force, slip, sign))

    def _add_disk_action(self, r: int, disk: int, point: ca.SX, force_after: ca.SX, moment_after: ca.SX,
                         force_before: ca.SX, moment_before: ca.SX) -> None:
        """Record the wrench the rod applies to `disk` at `point`.

        With n(s) the force the distal part of a rod exerts on its proximal part,
        a rod crossing a disk pushes on it with n(after) - n(before) (and the
        moment likewise); at a rod's start 'before' is zero, at its end 'after'.
        The disk's reaction on the rod is the negative.
        """
        force = force_after - force_before
        moment = moment_after - moment_before
        position, _ = self._disk_pose(disk)
        self._disk_force[disk] = self._disk_force[disk] + force
        self._disk_moment[disk] = self._disk_moment[disk] + moment + ca.cross(point - position, force)
        self.crossings.append(RodCrossing(r, len(self._crossing_force), disk))
        self._crossing_force.append(-force)
        self._crossing_moment.append(-moment)

    # ------------------------------------------------------------------ introspection
    def disk_pose_slices(self, disk: int) -> tuple[slice, slice]:
        """Slices of the position and quaternion of `disk` (>= 1) in :attr:`x`."""
        return self.variables.index(("disk_position", disk)), self.variables.index(("disk_quaternion", disk))

    def parameter_slices(self) -> dict[str, slice]:
        """Where every parameter block sits in :attr:`p` (disk wrenches column-major, 6 per disk)."""
        return {name: block.index for name, block in self.parameters.blocks.items()}

    def equation_rows(self, *kinds: EquationKind) -> np.ndarray:
        """Rows of :attr:`g` of every equation block of the given kinds, in order (read-only; kept per kinds)."""
        cached = self.__dict__.setdefault("_equation_rows_of", {})
        if kinds not in cached:
            wanted = set(kinds)
            rows = np.array([row for block in self.equations if block.kind in wanted
                             for row in range(block.rows.start, block.rows.stop)], dtype=int)
            rows.setflags(write=False)
            cached[kinds] = rows
        return cached[kinds]

    @property
    def variable_count(self) -> int:
        """Number of decision variables (equal to the number of equations)."""
        return int(self.x.numel())

    def carries_tendons(self, rod: int, segment: int) -> bool:
        """Whether segment `segment` of `rod` carries tendons along its length (continuous tendon model)."""
        return bool(self._carried_tendons(self.topology.rods[rod], segment))

    def segment_slot(self, rod: int, segment: int) -> int:
        """Column of (rod, segment) in the segment outputs."""
        return self._segment_index[(rod, segment)]

    @cached_property
    def residual_function(self) -> ca.Function:
        """(x, p) -> g, the scaled equations (built on first use, or read from the build cache's entry)."""
        stored = self.__dict__.pop("_residual_deferred", None)
        if stored is not None:
            return stored.function()
        return ca.Function("residual", [self.x, self.p], [self.g])

    @cached_property
    def parameter_jacobian(self) -> ca.Function:
        """(x, p) -> dg/dp, the scaled equations' derivative by the parameters (built on first use)."""
        return self._stored("parameter_jacobian") or ca.Function("jac_g_p", [self.x, self.p],
                                                                 [ca.jacobian(self.g, self.p)])

    def block_jacobian(self, block: str) -> ca.Function:
        """(x, p) -> dg/d(parameter block `block`), shape (n_x, block size), columns in ``p``'s order.

        Small where the block enters few equations (rod lengths: the last
        segment of each sliding rod; disk wrenches: the disk balances, linearly),
        so sensitivities and stability need not evaluate the whole
        :attr:`parameter_jacobian`. Built on first use and kept (the build
        cache stores those of :data:`PREBUILT_BLOCKS`).
        """
        functions = self.__dict__.setdefault("_block_jacobians", {})
        if block not in functions:
            symbol = ca.vec(self.parameters.symbols[block])
            functions[block] = ca.Function(f"jac_g_{block}", [self.x, self.p], [ca.jacobian(self.g, symbol)])
        return functions[block]

    def parameter_derivative(self, x: np.ndarray, p: np.ndarray, columns: np.ndarray) -> np.ndarray:
        """dg/dp at scaled `x` and parameters `p` for the entries `columns` of p, dense, shape (n_x, len(columns)).

        Evaluated block by block (:meth:`block_jacobian`) straight into numpy
        (:class:`~rodbot.formulation.dense_evaluation.DenseEvaluator`).
        """
        columns = np.asarray(columns, dtype=int).ravel()
        out = np.zeros((self.variable_count, columns.size))
        evaluators = self.__dict__.setdefault("_block_evaluators", {})
        for name, block in self.parameters.blocks.items():
            index = block.index
            wanted = np.flatnonzero((columns >= index.start) & (columns < index.stop))
            if wanted.size == 0:
                continue
            if name not in evaluators:
                evaluators[name] = DenseEvaluator(self.block_jacobian(name))
            out[:, wanted] = evaluators[name](x, p)[0][:, columns[wanted] - index.start]
        return out

    def actuation_force_values(self, x: np.ndarray, p: np.ndarray) -> list[np.ndarray]:
        """:attr:`actuation_force_jacobians` at scaled `x` and parameters `p`, as dense numpy arrays.

        Returns [F (rods, 1) [N], dF/dx (rods, n_x), dF/dp (rods, n_p)], evaluated
        without DM conversions (:class:`~rodbot.formulation.dense_evaluation.DenseEvaluator`).
        """
        evaluator = self.__dict__.get("_force_evaluator")
        if evaluator is None:
            evaluator = self.__dict__["_force_evaluator"] = DenseEvaluator(self.actuation_force_jacobians)
        return evaluator(x, p)

    @cached_property
    def actuation_force_jacobians(self) -> ca.Function:
        """(x, p) -> (F, dF/dx, dF/dp): the actuation rods' axial base forces [N] and their derivatives.

        Built on first use; F has shape (rod_count, 1), tension positive.
        """
        forces = ca.vertcat(*[force for force, rod in zip(self.base_axial_forces, self.topology.rods)
                              if rod.kind == "actuation"])
        return ca.Function("base_forces", [self.x, self.p],
                           [forces, ca.jacobian(forces, self.x), ca.jacobian(forces, self.p)])
