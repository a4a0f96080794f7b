#!/usr/bin/env python3
"""Independent Exudyn peer of flexcrank's slider-crank: accuracy reference and speed peer.

The mechanism is the slider-crank of M. Hac's paper (config/paper-max-stiffness.yaml,
Table 1, maximal-stiffness rod), modelled here from scratch with Exudyn, a C++ flexible
multibody code (PyPI `exudyn`, version pinned in requirements.txt). SI units throughout.

Model
-----
* Crank O-A (r = 0.1, A_c = 1.107e-3, rho = 2710): a RIGID body, ObjectRigidBody2D on a
  NodeRigidBody2D placed at its centre of mass (r/2 along the crank), mass
  m_c = rho A_c r, inertia about the centre m_c r^2/12 (so m_c r^2/3 about O, the uniform
  bar of the paper's one crank element; the crank's elasticity is not modelled). The
  node's rotation coordinate IS the crank angle phi (counter-clockwise from +x, not
  wrapped; phi = 0 puts A at (0.1, 0)). An ObjectJointRevolute2D pins the crank point
  (-r/2, 0) (local) to the fixed origin O.
* Connecting rod A-B (l = 0.4, A = 1.225e-4, I = 2.726e-9, E = 0.71e11, rho = 2710):
  N (default 8, even) ObjectANCFCable2D elements (planar Euler-Bernoulli ANCF cable:
  cubic Hermite positions, nodes NodePoint2DSlope1 with coordinates position and slope
  dr/dx), initially straight and unstressed from A (0.1, 0) to B (0.5, 0),
  massPerLength = rho A, axialStiffness = E A, bendingStiffness = E I, default Gauss
  orders (useReducedOrderIntegration = 0). The cable is geometrically exact
  (large rotation, nonlinear strain), so the rod's rigid motion and its elastic
  deflection are one coupled system, unlike flexcrank's one-way model.
  Its first node's position is joined to the crank tip A by an ObjectJointRevolute2D
  (position only; the slope, i.e. the rod's rotation at A, is free).
* Damping: stiffness-proportional Rayleigh damping C = beta K, beta = 9.03e-7 s, as
  axialDamping = beta E A and bendingDamping = beta E I. Exudyn's CObjectANCFCable2D
  (main/src/Objects/CObjectANCFCable2D.cpp) computes the axial force as
  EA (eps - eps0) + axialDamping * d(eps)/dt and the bending moment as
  EI (kappa - kappa0) + bendingDamping * d(kappa)/dt, integrated against delta eps
  and delta kappa in the virtual work; so the damping coefficients multiply the strain
  rates exactly where EA and EI multiply the strains, and the linearised damping matrix
  is beta times the linearised (material) stiffness matrix. (The item docstring writes
  the damping virtual work without the coefficient; the source has it.)
  Names: Exudyn >= 1.12.258 calls them axialDamping/bendingDamping (the older
  physicsAxialDamping/physicsBendingDamping still work with a DeprecationWarning).
* Slider at B: a 0.2 kg ObjectMassPoint2D on its own NodePoint2D, joined to the rod's
  last node position by an ObjectJointRevolute2D; its y coordinate is held at 0 by an
  ObjectConnectorCoordinate against ground (the guide line y = 0). No gravity, no
  friction.
* Drive torque M_t = 0.1 + 0.1 sin(phi) N m on the crank (the paper's eq. 13;
  --mt0 and --mt1 set another law, e.g. --mt0 2 --mt1 0 for a constant 2 N m). Exudyn's symbolic
  (C++ expression-tree) user functions cannot read the state inside a load, so the
  torque is applied as the spring force of an ObjectConnectorCoordinateSpringDamperExt
  between a ground coordinate and the crank's rotation coordinate, with a symbolic
  springForceUserFunction returning -(0.1 + 0.1 sin(displacement)): the connector adds
  +f to the left-hand side of the crank coordinate, so -f is the applied torque;
  displacement = phi - 0 = phi. Its Jacobian is computed numerically by Exudyn (so the
  d M_t / d phi term is in the Newton matrix). `--torque python` applies the same torque
  as a LoadTorqueVector with a Python loadVectorUserFunction reading phi from the node
  (slow: a Python call per residual evaluation); `--torque python-connector` uses the
  connector with a plain Python user function. They agree to the Newton tolerance
  (5e-9 rad in phi after 0.3 s; the Python load has no d M_t / d phi in the Jacobian).
  Cost, 8 elements, per simulated second (about 5.4e5 Newton iterations, one torque
  evaluation each): symbolic 3.2 .. 3.4 s, python-connector 3.5 .. 3.6 s, python load
  4.25 .. 4.3 s (about 1.9 us per Python call).
* Initial state: phi = 0, all velocities 0, elastic deflections 0 (the straight
  reference configuration); initial accelerations computed from the equations of
  motion (generalizedAlpha.computeInitialAccelerations = True, the default).

Solver
------
exu.SolveDynamic with the implicit GeneralizedAlpha solver in its Newmark form:
generalizedAlpha.useNewmark = True, newmarkBeta = 0.25, newmarkGamma = 0.5, i.e. the
trapezoidal (average-acceleration) Newmark rule, no numerical damping (in that form
Exudyn ignores generalizedAlpha.spectralRadius and uses rho = 1, alpha_m = alpha_f = 1/2
internally, see CSolverImplicitSecondOrder.cpp; it is set to 1 here anyway). Fixed step
h = 1e-5 s (adaptiveStep = False: a failed step stops the run instead of shrinking h).
Dense linear solver (EXUdense, the default), one thread.

* Constraints at velocity level (useIndex2Constraints = True; with useNewmark this is
  Exudyn's TrapezoidalIndex2), by default. With index-3 (position-level) constraints the
  undamped trapezoidal rule carries a spurious mode, velocities alternating sign every
  step while the positions do not move, which Newton's stopping error excites and
  nothing damps: with the modified Newton below, omega sampled every 1 ms was then off
  dphi/dt by up to 1.5 rad/s near t = 1 s, while phi was right to 3e-4 rad
  (`--constraints index3` to see it). Index 2 removes it; the price is a drift of the
  position constraints, reported as max_constraint_drift_m (7e-9 m over 2 s).
* `--newton modified` (default, the speed peer): Exudyn's default modified Newton
  (Jacobian kept across steps, recomputed when the contraction is poor), error = L2
  norm of the residual, relativeTolerance 1e-7 and absoluteTolerance 1e-6 N. The
  absolute tolerance asked for, 1e-9, cannot be met: the residual has a round-off floor
  of a few 1e-8 N with 8 elements (EA = 8.7e6 N times the rounding of absolute nodal
  coordinates of 0.1 .. 0.5 m over 0.05 m elements), so Newton stalls and the run stops
  within the first steps; so it does with 3e-8 N (2 elements: floor about 1e-9 N).
  1e-7 N ran 2 s with these index-2 constraints but stalled at t = 1.17 s with index-3
  ones; 1e-6 N keeps a factor 10 above the floor. The relative tolerance is measured
  against each step's first residual (about 0.1 N) and so never decides. Tolerances
  1e-5, 1e-6, 1e-7 N give phi(2 s) within 1.6e-4 rad of each other.
* `--newton full` (the accuracy cross-check and the rigid check): full Newton
  (Jacobian every iteration), error = L2 norm of the Newton increment of the
  coordinates (newton.residualMode = 1), relative = absolute tolerance 1e-12: it does
  not depend on the stiffness, whereas the residual floor grows with E (about 5e-4 N
  with --stiff-factor 10000, where the modified Newton with 1e-6 N stalls). Over 2 s
  it agrees with the default to 4.4e-5 rad in phi, 1.5e-3 rad/s in omega and 1.4 nm in
  the peak midspan deflection, at about 6 times the cost (18 s per simulated second).

No solution file, no rendering, no solver-information file; the outputs are Exudyn
sensors stored in memory (storeInternal, writeToFile False, written every 1 ms).
wall_s is time.perf_counter() around exu.SolveDynamic alone (not the import, the model
build or the CSV). `--fast` imports exudynCPPfast (Exudyn's build without range checks,
with AVX2): 10 .. 17 % faster, results equal to about 1e-8 rad (other rounding).

Output CSV (--output), one row every 1 ms from t = 0:
  t, phi, omega (crank angle, not wrapped, and angular velocity),
  psi (angle of the chord A->B of the deformed rod from +x),
  slider_x, slider_v (slider position and velocity along the guide),
  mid_defl: with P_A, P_M, P_B the rod's first, middle and last node positions,
  e = (P_B - P_A)/|P_B - P_A|, n = (-e_y, e_x), mid_defl = (P_M - (P_A + P_B)/2) . n (m).
The last stdout line is one JSON object (see `summary` below).

`--rigid-check` also integrates the rigid mechanism J(phi) phi'' + J'(phi) phi'^2 / 2 = M_t
(RK4, step h, plain Python, independent of Exudyn) with
J = m_c r^2/3 + m_rod |dG/dphi|^2 + m_rod l^2/12 (dpsi/dphi)^2 + m_s (dx_B/dphi)^2,
sin psi = -r sin phi / l, x_B = r cos phi + l cos psi, G = (A + B)/2, m_rod = rho A l,
the derivatives of psi, x_B, G analytic and J' by a central difference (1e-6 rad), and
adds its phi and omega at t_end and the largest |phi_exudyn - phi_rigid| over the 1 ms
samples to the JSON; meaningful with --stiff-factor 10000 (E of the rod multiplied).

Usage: PYTHON benches/peers/exudyn_slider_crank.py --elements 8 --duration 2 --output out.csv
       [--h 1e-5] [--stiff-factor 1] [--torque symbolic|python|python-connector]
       [--constraints index2|index3] [--newton modified|full] [--fast] [--rigid-check]
  rigid check: ... --stiff-factor 10000 --newton full --rigid-check
PYTHON: the venv of benches/peers/setup-venv (prints its path).
"""

import argparse
import json
import math
import os
import sys
import time

# Determinism: ignore any ~/.exudyn/config.json override settings.
os.environ.setdefault("EXUDYN_NO_USER_SETTINGS", "1")

R, A_C, RHO = 0.1, 1.107e-3, 2710.0            # crank
L, A_ROD, I_ROD, E = 0.4, 1.225e-4, 2.726e-9, 0.71e11   # rod
M_SLIDER = 0.2
BETA = 9.03e-7
MT0, MT1 = 0.1, 0.1
SAMPLE = 1e-3


def torque(phi):
    return MT0 + MT1 * math.sin(phi)


def build(exu, n_el, stiff_factor, torque_mode, speed=None, ramp=0.02, slider_mass=None):
    """Builds the model; returns (SC, mbs, sensors dict, keep-alive list)."""
    import exudyn.itemInterface as ii
    from exudyn.advancedUtilities import CreateSymbolicUserFunction

    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    keep = []

    ground = mbs.AddObject(ii.ObjectGround())
    n_ground = mbs.AddNode(ii.NodePointGround(referenceCoordinates=[0, 0, 0]))
    m_ground_coord = mbs.AddMarker(ii.MarkerNodeCoordinate(nodeNumber=n_ground, coordinate=0))
    m_O = mbs.AddMarker(ii.MarkerBodyPosition(bodyNumber=ground, localPosition=[0, 0, 0]))

    # crank: rigid body, node at the centre of mass
    m_c = RHO * A_C * R
    n_crank = mbs.AddNode(ii.NodeRigidBody2D(referenceCoordinates=[R / 2, 0, 0]))
    crank = mbs.AddObject(ii.ObjectRigidBody2D(nodeNumber=n_crank, mass=m_c,
                                               inertia=m_c * R**2 / 12))
    m_crank_O = mbs.AddMarker(ii.MarkerBodyPosition(bodyNumber=crank, localPosition=[-R / 2, 0, 0]))
    m_crank_A = mbs.AddMarker(ii.MarkerBodyPosition(bodyNumber=crank, localPosition=[R / 2, 0, 0]))
    mbs.AddObject(ii.ObjectJointRevolute2D(markerNumbers=[m_O, m_crank_O]))

    # rod: N ANCF cable elements from A to B
    le = L / n_el
    ea, ei = E * stiff_factor * A_ROD, E * stiff_factor * I_ROD
    rod_nodes = [mbs.AddNode(ii.NodePoint2DSlope1(referenceCoordinates=[R + i * le, 0, 1, 0]))
                 for i in range(n_el + 1)]
    for i in range(n_el):
        mbs.AddObject(ii.ObjectANCFCable2D(
            nodeNumbers=[rod_nodes[i], rod_nodes[i + 1]], length=le, massPerLength=RHO * A_ROD,
            axialStiffness=ea, bendingStiffness=ei,
            axialDamping=BETA * ea, bendingDamping=BETA * ei))
    m_rod_A = mbs.AddMarker(ii.MarkerNodePosition(nodeNumber=rod_nodes[0]))
    m_rod_B = mbs.AddMarker(ii.MarkerNodePosition(nodeNumber=rod_nodes[-1]))
    mbs.AddObject(ii.ObjectJointRevolute2D(markerNumbers=[m_crank_A, m_rod_A]))

    # slider: point mass on the guide y = 0, pinned to the rod's end
    n_slider = mbs.AddNode(ii.NodePoint2D(referenceCoordinates=[R + L, 0]))
    mbs.AddObject(ii.ObjectMassPoint2D(nodeNumber=n_slider,
                                       mass=M_SLIDER if slider_mass is None else slider_mass))
    m_slider = mbs.AddMarker(ii.MarkerNodePosition(nodeNumber=n_slider))
    mbs.AddObject(ii.ObjectJointRevolute2D(markerNumbers=[m_rod_B, m_slider]))
    m_slider_y = mbs.AddMarker(ii.MarkerNodeCoordinate(nodeNumber=n_slider, coordinate=1))
    mbs.AddObject(ii.ObjectConnectorCoordinate(markerNumbers=[m_ground_coord, m_slider_y]))

    # drive: the crank's speed held (--speed: ramped from rest to W over
    # --ramp s, then constant, as a velocity-level coordinate constraint),
    # or the torque M_t = mt0 + mt1 sin(phi)
    if speed is not None:
        m_phi = mbs.AddMarker(ii.MarkerNodeCoordinate(nodeNumber=n_crank, coordinate=2))

        def speed_uf(mbs_, t, itemNumber, lOffset):
            return speed * min(1.0, t / ramp) if ramp > 0 else speed
        keep.append(speed_uf)
        mbs.AddObject(ii.ObjectConnectorCoordinate(
            markerNumbers=[m_ground_coord, m_phi], velocityLevel=True,
            offsetUserFunction_t=speed_uf))
    elif torque_mode == "python":
        m_crank_rigid = mbs.AddMarker(ii.MarkerNodeRigid(nodeNumber=n_crank))
        coords = exu.OutputVariableType.Coordinates

        def load_uf(mbs_, t, load):
            return [0.0, 0.0, torque(mbs_.GetNodeOutput(n_crank, coords)[2])]
        keep.append(load_uf)
        mbs.AddLoad(ii.LoadTorqueVector(markerNumber=m_crank_rigid, loadVector=[0, 0, 0],
                                        loadVectorUserFunction=load_uf))
    else:
        m_phi = mbs.AddMarker(ii.MarkerNodeCoordinate(nodeNumber=n_crank, coordinate=2))
        # stiffness, damping and friction all 0, the user function gives the whole force;
        # frictionProportionalZone != 0 only so that no friction data node is required
        conn = mbs.AddObject(ii.ObjectConnectorCoordinateSpringDamperExt(
            markerNumbers=[m_ground_coord, m_phi], frictionProportionalZone=1.0))

        def spring_uf(mbs_, t, itemNumber, displacement, velocity, stiffness, damping, offset,
                      velocityOffset, dynamicFriction, staticFrictionOffset, exponentialDecayStatic,
                      viscousFriction, frictionProportionalZone):
            return -(MT0 + MT1 * esin(displacement))
        if torque_mode == "symbolic":
            esin = exu.symbolic.sin
            uf = CreateSymbolicUserFunction(mbs, spring_uf, "springForceUserFunction", conn)
        else:
            esin = math.sin
            uf = spring_uf
        keep.append(uf)
        mbs.SetObjectParameter(conn, "springForceUserFunction", uf)

    ovt = exu.OutputVariableType

    def sensor(node, var):
        return mbs.AddSensor(ii.SensorNode(nodeNumber=node, outputVariableType=var,
                                           storeInternal=True, writeToFile=False))
    sensors = {
        "crank_q": sensor(n_crank, ovt.Coordinates),
        "crank_v": sensor(n_crank, ovt.Coordinates_t),
        "A": sensor(rod_nodes[0], ovt.Position),
        "M": sensor(rod_nodes[n_el // 2], ovt.Position),
        "B": sensor(rod_nodes[-1], ovt.Position),
        "slider_p": sensor(n_slider, ovt.Position),
        "slider_v": sensor(n_slider, ovt.Velocity),
    }
    mbs.Assemble()
    return SC, mbs, sensors, keep


def settings(exu, a):
    """Simulation settings: Newmark (trapezoidal) rule, fixed step, sensors only."""
    s = exu.SimulationSettings()
    ti = s.timeIntegration
    ti.numberOfSteps = int(round(a.duration / a.h))
    ti.endTime = ti.numberOfSteps * a.h
    ti.adaptiveStep = False
    ti.automaticStepSize = False
    ti.verboseMode = a.verbose
    ti.stepInformation = 0
    ga = ti.generalizedAlpha
    ga.useNewmark = True
    ga.newmarkBeta = 0.25
    ga.newmarkGamma = 0.5
    ga.spectralRadius = 1.0             # ignored by Exudyn when useNewmark = True
    ga.useIndex2Constraints = a.constraints == "index2"
    ga.computeInitialAccelerations = True
    nw = ti.newton
    if a.newton == "modified":
        nw.useModifiedNewton = True
        nw.residualMode = 0             # error = L2 norm of the residual (forces and constraints)
        nw.relativeTolerance = a.rel_tol
        nw.absoluteTolerance = a.abs_tol
    else:
        nw.useModifiedNewton = False
        nw.residualMode = 1             # error = L2 norm of the Newton increment of the coordinates
        nw.relativeTolerance = a.inc_tol
        nw.absoluteTolerance = a.inc_tol
    s.solution.file.write = False
    s.solution.sensors.active = True
    s.solution.sensors.writePeriod = SAMPLE
    s.solution.restart.write = False
    s.solution.solverInformationFileName = ""
    s.show.computationTime = False
    s.show.statistics = False
    s.parallel.numberOfThreads = 1
    return s


def rigid_reference(t_end, h):
    """Rigid slider-crank J(phi) phi'' + J'(phi) phi'^2/2 = M_t(phi) by RK4; phi at every 1 ms."""
    m_c, m_rod = RHO * A_C * R, RHO * A_ROD * L

    def geometry(phi):
        s, c = math.sin(phi), math.cos(phi)
        psi = math.asin(-R * s / L)
        dpsi = -R * c / (L * math.cos(psi))
        dxb = -R * s - L * math.sin(psi) * dpsi
        dgx, dgy = (-R * s + dxb) / 2, R * c / 2
        return m_c * R**2 / 3 + m_rod * (dgx**2 + dgy**2) + m_rod * L**2 / 12 * dpsi**2 + M_SLIDER * dxb**2

    def rhs(phi, om):
        d = 1e-6
        dj = (geometry(phi + d) - geometry(phi - d)) / (2 * d)
        return om, (torque(phi) - 0.5 * dj * om * om) / geometry(phi)

    n = int(round(t_end / h))
    every = int(round(SAMPLE / h))
    phi, om, out = 0.0, 0.0, [0.0]
    for i in range(1, n + 1):
        k1 = rhs(phi, om)
        k2 = rhs(phi + h / 2 * k1[0], om + h / 2 * k1[1])
        k3 = rhs(phi + h / 2 * k2[0], om + h / 2 * k2[1])
        k4 = rhs(phi + h * k3[0], om + h * k3[1])
        phi += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        om += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        if i % every == 0:
            out.append(phi)
    return out, om


def main():
    global MT0, MT1
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--elements", type=int, default=8, help="rod elements (even)")
    ap.add_argument("--duration", type=float, default=1.0, help="simulated time (s)")
    ap.add_argument("--output", default=None, help="CSV file, one row every 1 ms")
    ap.add_argument("--h", type=float, default=1e-5, help="time step (s), must divide 1 ms")
    ap.add_argument("--stiff-factor", type=float, default=1.0, help="multiplies the rod's E")
    ap.add_argument("--mt0", type=float, default=MT0, help="torque law M_t = mt0 + mt1 sin(phi): mt0 (N m)")
    ap.add_argument("--mt1", type=float, default=MT1, help="torque law: mt1 (N m)")
    ap.add_argument("--speed", type=float, default=None,
                    help="hold the crank at this speed (rad/s) instead of driving it by the torque law")
    ap.add_argument("--ramp", type=float, default=0.02, help="with --speed: time to reach it from rest (s)")
    ap.add_argument("--slider-mass", type=float, default=None, help="slider mass (kg), default the paper's")
    ap.add_argument("--torque", choices=["symbolic", "python", "python-connector"], default="symbolic")
    ap.add_argument("--constraints", choices=["index2", "index3"], default="index2")
    ap.add_argument("--newton", choices=["modified", "full"], default="modified")
    ap.add_argument("--rel-tol", type=float, default=1e-7, help="modified Newton: relative residual tolerance")
    ap.add_argument("--abs-tol", type=float, default=1e-6, help="modified Newton: absolute residual tolerance (N)")
    ap.add_argument("--inc-tol", type=float, default=1e-12, help="full Newton: Newton increment tolerance")
    ap.add_argument("--fast", action="store_true", help="use exudynCPPfast (no range checks, AVX2)")
    ap.add_argument("--rigid-check", action="store_true", help="also integrate the rigid mechanism")
    ap.add_argument("--verbose", type=int, default=0, help="Exudyn timeIntegration.verboseMode")
    a = ap.parse_args()
    if a.elements < 2 or a.elements % 2:
        ap.error("--elements must be even (a node at midspan)")
    if abs(SAMPLE / a.h - round(SAMPLE / a.h)) > 1e-9:
        ap.error("--h must divide 1 ms")
    MT0, MT1 = a.mt0, a.mt1

    if a.fast:
        sys.exudynFast = True
    import numpy as np
    import exudyn as exu

    SC, mbs, sensors, keep = build(exu, a.elements, a.stiff_factor, a.torque,
                                   a.speed, a.ramp, a.slider_mass)
    s = settings(exu, a)
    t0 = time.perf_counter()
    # A run whose Newton iteration fails (the rod buckled past what the
    # step resolves) still writes what it computed, and says where it
    # stopped; it then exits 3.
    terminated = None
    try:
        exu.SolveDynamic(mbs, s)
    except exu.SolverError as err:
        terminated = str(err)
    wall = time.perf_counter() - t0
    it = mbs.sys["dynamicSolver"].it

    d = {k: np.asarray(mbs.GetSensorStoredData(v)) for k, v in sensors.items()}
    t = np.round(d["crank_q"][:, 0], 12)   # the solver's time, sum of steps: 0.9900000000000001
    phi, omega = d["crank_q"][:, 3], d["crank_v"][:, 3]
    pa, pm, pb = d["A"][:, 1:3], d["M"][:, 1:3], d["B"][:, 1:3]
    chord = pb - pa
    e = chord / np.linalg.norm(chord, axis=1)[:, None]
    nrm = np.stack([-e[:, 1], e[:, 0]], axis=1)
    mid = np.einsum("ij,ij->i", pm - 0.5 * (pa + pb), nrm)
    psi = np.arctan2(chord[:, 1], chord[:, 0])
    sp, sv = d["slider_p"][:, 1:3], d["slider_v"][:, 1]
    if a.output:
        cols = np.column_stack([t, phi, omega, psi, sp[:, 0], sv, mid])
        with open(a.output, "w") as f:
            f.write("t,phi,omega,psi,slider_x,slider_v,mid_defl\n")
            for row in cols:
                f.write(",".join(repr(float(x)) for x in row) + "\n")

    # constraint violation (index-2 constraints let positions drift)
    com = np.column_stack([R / 2 + d["crank_q"][:, 1], d["crank_q"][:, 2]])
    half = 0.5 * R * np.column_stack([np.cos(phi), np.sin(phi)])
    drift = max(np.max(np.linalg.norm(com - half, axis=1)),          # O
                np.max(np.linalg.norm(pa - (com + half), axis=1)),   # A
                np.max(np.linalg.norm(pb - sp, axis=1)),             # B
                np.max(np.abs(sp[:, 1])))                            # guide

    def at(time_s):
        i = int(np.argmin(np.abs(t - time_s)))
        return {"t": float(t[i]), "phi": float(phi[i]), "omega": float(omega[i])}

    summary = {
        "elements": a.elements, "h": a.h, "duration": a.duration, "stiff_factor": a.stiff_factor,
        "torque": a.torque, "constraints": a.constraints, "newton": a.newton,
        "module": "exudynCPPfast" if a.fast else "exudynCPP",
        "wall_s": wall, "wall_per_simulated_s": wall / a.duration,
        "t_end": float(t[-1]), "phi_end": float(phi[-1]), "omega_end": float(omega[-1]),
        "at_1s": at(1.0) if t[-1] >= 1.0 - 1e-9 else None,
        "peak_abs_mid_defl": float(np.max(np.abs(mid))),
        "t_peak_abs_mid_defl": float(t[int(np.argmax(np.abs(mid)))]),
        "max_constraint_drift_m": float(drift),
        "samples": int(len(t)), "steps": int(s.timeIntegration.numberOfSteps),
        "newton_iterations": int(it.newtonStepsCount),
        "newton_jacobians": int(it.newtonJacobiCount),
        "rejected_modified_newton_steps": int(it.rejectedModifiedNewtonSteps),
        "exudyn_version": exu.config.Version(),
        "terminated": terminated,
    }
    if a.rigid_check:
        ref, om_ref = rigid_reference(a.duration, a.h)
        n = min(len(ref), len(phi))
        summary["rigid_phi_end"] = ref[-1]
        summary["rigid_omega_end"] = om_ref
        summary["max_abs_phi_minus_rigid"] = float(np.max(np.abs(phi[:n] - np.asarray(ref[:n]))))
    print(json.dumps(summary))
    if terminated:
        sys.exit(3)


if __name__ == "__main__":
    main()
