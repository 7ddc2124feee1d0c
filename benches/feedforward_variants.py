"""Two-degree-of-freedom feedforward variants against issue 13's overshoot target:
``python benches/feedforward_variants.py [n_samples]``.

``feedforward=True`` commands ``u = -K m + F0 r + F1 r'``; on the slope scenario it meets the
ramp targets but overshoots (pitch 21.5 %, depth 0.72 %). This script measures the natural
two-degree-of-freedom alternatives with a small numpy model of the core's loop (RK4 with
``dt = 0.01`` s, references at the stage times, the in-step rate; with ``Ts`` the sampled
controller of :mod:`mares_ea.simulate`: command and integrator update at ``t_k``, held
command). It first checks that model against :func:`mares_ea.simulate` on the runs the core
can fly (no feedforward and ``feedforward=True``, continuous and ``Ts = 0.1`` s), then prints
per variant: ``|e_z|`` at the ramp's end (20 s), ``max |e_z|`` over 8-20 s, depth and pitch
overshoot (%), and the 1 m depth step's overshoot (%) and 2 % settling time (s).

Variants (``r_s``: the reference's ramp part, the integral of its in-segment rate, so
steps are not in it; ``v``: that rate):

* ``ramp``: ``F0 r_s + F1 v``, steps left to the integrators (the paper's no-overshoot
  step response);
* ``ramp+lag tau``: the same with the rate through ``tau v_f' = v - v_f`` on the feedforward
  path only (``F0 r_s + F1 v_f``, or ``consistent``: ``F0 int(v_f) + F1 v_f``); the
  integrators remove what the lag leaves;
* ``model tau``: a consistent reference model: ``r_m = int(v_f)``, ``v_f`` as above, and the
  acceleration feedforward ``F2 a`` with ``a = (v - v_f) / tau``, ``F2 = N_u2 + K_x N_x2``,
  ``[A_p B_p; C_p 0] [N_x2; N_u2] = [N_x1; 0]`` (for MARES ``N_x1`` lies in the range of
  ``B_p``, so ``N_x2 = 0``: the model's state ``N_x0 r_m + N_x1 v_f`` is continuous and
  exactly a plant trajectory). Integrators on ``r`` (the paper's), or on the model
  (``int=model``: step part plus ``r_m``, the classic model-following form; then the output
  is the model's, which never overshoots, but lags the ramp by ``tau |v|``);
* ``model-avg tau`` (sampled only): ``model``, but the sampled controller holds the model's
  command averaged over the coming period (exact for a rate constant over the period)
  instead of its value at ``t_k``.

The depth step has no ramp part, so every variant flies it as the paper design does (its
columns are the same on every row by construction; they are computed, not copied).

Measured (2026-12-16, this script; the model matches simulate to 3.3e-12 on the four check
runs). Columns: ``Ts`` (s, ``-``: continuous), ``|e_z|`` at 20 s and its maximum over 8-20 s
(m), slope overshoot of depth and pitch (%), peak heave force ``|Z|`` (N) and pitch moment
``|M|`` (N m) commanded on the slope, the 1 m depth step's overshoot (%) and 2 % settling
time (s)::

    (slowest closed-loop time constant 0.6667 s)
    variant                         Ts  ez(20)  ez8-20   OS z  OS th |Z|max   |M| stepOS settl
    paper (no feedforward)           -  0.3819  0.3819  0.000  0.000     33   3.4  0.000  3.73
    full (feedforward=True)          -  0.0000  0.0002  0.723 21.483    159  42.8 24.573  3.85
    ramp                             -  0.0000  0.0053  0.723  2.115    103   3.8  0.000  3.73
    ramp+lag 0.25                    -  0.0000  0.0122  1.473  3.975     73   3.3  0.000  3.73
    ramp+lag consistent 0.25         -  0.0000  0.0007  1.940  2.989     60   3.2  0.000  3.73
    ramp+lag 0.667                   -  0.0000  0.0260  1.906  5.247     64   3.0  0.000  3.73
    ramp+lag consistent 0.667        -  0.0000  0.0241  3.172  4.836     50   3.3  0.000  3.73
    ramp+lag 2                       -  0.0001  0.0299  2.315  6.574     58   2.9  0.000  3.73
    ramp+lag consistent 2            -  0.0004  0.1356  5.192  8.669     43   3.3  0.000  3.73
    model 0.02                       -  0.0000  0.0019  0.133  0.175    806   3.5  0.000  3.73
    model 0.02 int=model             -  0.0052  0.0052  0.000  0.000    806   3.6  0.000  3.73
    model 0.05                       -  0.0000  0.0014  0.328  0.437    322   3.5  0.000  3.73
    model 0.05 int=model             -  0.0129  0.0129  0.000  0.000    322   3.6  0.000  3.73
    model 0.1                        -  0.0000  0.0004  0.636  0.868    161   3.5  0.000  3.73
    model 0.1 int=model              -  0.0259  0.0259  0.000  0.000    161   3.6  0.000  3.73
    model 0.2                        -  0.0000  0.0020  1.182  1.690     81   3.5  0.000  3.73
    model 0.2 int=model              -  0.0518  0.0518  0.000  0.000     81   3.6  0.000  3.73
    model 0.5                        -  0.0000  0.0162  2.406  3.716     46   3.4  0.000  3.73
    model 0.5 int=model              -  0.1294  0.1294  0.000  0.000     40   3.6  0.000  3.73
    paper (no feedforward)         0.1  0.3819  0.3821  0.004  0.018     33   4.1  0.041  3.40
    full (feedforward=True)        0.1  0.0000  0.0010  0.631 22.799    159  42.8 25.915  3.72
    ramp                           0.1  0.0000  0.0043  0.631  2.045    103   4.8  0.041  3.40
    ramp+lag 0.25                  0.1  0.0000  0.0126  1.651  4.500     82   3.7  0.041  3.40
    ramp+lag consistent 0.25       0.1  0.0000  0.0016  2.065  3.150     66   3.7  0.041  3.40
    ramp+lag 0.667                 0.1  0.0000  0.0273  2.049  5.640     70   3.4  0.041  3.40
    ramp+lag consistent 0.667      0.1  0.0000  0.0225  3.271  4.975     52   3.9  0.041  3.40
    ramp+lag 2                     0.1  0.0001  0.0318  2.433  6.875     61   3.3  0.041  3.40
    ramp+lag consistent 2          0.1  0.0004  0.1357  5.323  9.013     43   4.0  0.041  3.40
    model 0.1                      0.1  0.0000  0.0009  0.494  1.185    161   4.4  0.041  3.40
    model 0.1 int=model            0.1  0.0259  0.0260  0.118  0.418    161   4.4  0.041  3.40
    model 0.2                      0.1  0.0000  0.0022  1.114  1.835     81   4.2  0.041  3.40
    model 0.2 int=model            0.1  0.0518  0.0518  0.042  0.152     81   4.3  0.041  3.40
    model 0.5                      0.1  0.0000  0.0153  2.466  3.917     48   4.2  0.041  3.40
    model 0.5 int=model            0.1  0.1294  0.1295  0.000  0.015     41   4.3  0.041  3.40
    model-avg 0.01                 0.1  0.0000  0.0024  0.210  0.970    262   5.5  0.041  3.40
    model-avg 0.01 int=model       0.1  0.0026  0.0027  0.144  0.970    262   5.5  0.041  3.40
    model-avg 0.02                 0.1  0.0000  0.0024  0.222  0.859    249   5.3  0.041  3.40
    model-avg 0.02 int=model       0.1  0.0052  0.0052  0.089  0.859    249   5.3  0.041  3.40
    model-avg 0.05                 0.1  0.0000  0.0021  0.276  0.642    202   4.7  0.041  3.40
    model-avg 0.05 int=model       0.1  0.0129  0.0130  0.000  0.642    202   4.7  0.041  3.40
    model-avg 0.1                  0.1  0.0000  0.0014  0.432  0.497    142   4.6  0.041  3.40
    model-avg 0.1 int=model        0.1  0.0259  0.0259  0.000  0.491    142   4.6  0.041  3.40
    model-avg 0.2                  0.1  0.0000  0.0006  0.910  1.223     87   4.4  0.041  3.40
    model-avg 0.2 int=model        0.1  0.0518  0.0518  0.000  0.352     87   4.5  0.041  3.40

``python benches/feedforward_variants.py 60`` adds the variants on the plants of a
fixed-gain sweep over ``mares.uncertainty(0.2)`` (seed 2026; gain and feedforward nominal, as
a vehicle flies them; the model matches the sweep's metrics on its first sample to 5e-14):
P(overshoot <= 0.5 %) of depth and pitch, P(all three targets), quantiles of ``|e_z(20 s)|``::

    variant                         Ts  P(z) P(th) P(all)     q50     q95
    full (feedforward=True)          -  0.00  0.00   0.00  0.0000  0.0000
    ramp                             -  0.00  0.00   0.00  0.0000  0.0000
    model 0.05                       -  1.00  0.57   0.57  0.0000  0.0000
    model 0.02 int=model             -  1.00  1.00   1.00  0.0052  0.0052
    model-avg 0.1                  0.1  0.82  0.37   0.37  0.0000  0.0000

Conclusions (targets: ``|e_z(20 s)| <= 0.01`` m, ``max |e_z|`` 8-20 s ``<= 0.05`` m, both
overshoots ``<= 0.5`` %):

* ``ramp`` leaves the steps to the integrators (pitch 21.5 -> 2.1 %) but the depth
  overshoot (0.72 %) is unchanged: it is the closed loop's answer to the jump of the
  steady state ``N_x1 dv`` when the rate stops, the same in both.
* Smoothing the feedforward's rate alone (``ramp+lag``, either form, any ``tau`` including
  the slowest closed-loop time constant) makes both overshoots worse: the model's state is
  not a plant trajectory, the integrators charge on the mismatch and discharge past the
  target.
* The consistent reference model with acceleration feedforward (``model``) and the paper's
  integrators meets all three targets continuous for ``tau <= 0.05`` s (0.33 % / 0.44 %;
  ``tau = 0.02`` s: 0.13 % / 0.18 %), but on the perturbed plants the pitch target holds in
  only 57 % (``tau = 0.05`` s): the nominal model is not the flown plant's trajectory and the
  integrators charge on the difference.
* With the integrators on the model (``int=model``, model following) the nominal output is
  the model's, a first-order-filtered ramp that never overshoots: 0 % / 0 % for every
  ``tau``, and 60 of 60 perturbed plants meet all three targets at ``tau = 0.02`` s. The
  price is the ramp-end error ``tau |v|`` (the target needs ``tau <= 0.039`` s) and a
  heave-force pulse ``~ m_eff |dv| / tau`` when the rate jumps (806 N at 0.02 s, against
  159 N for ``feedforward=True`` and 33 N for the paper design; far beyond the 10 N
  thrusters, so it only holds unsaturated).
* Sampled (``Ts = 0.1`` s) the model's command at ``t_k`` held over the period is not the
  model's: ``tau = Ts`` gives pitch 1.18 %. Holding the model's period average
  (``model-avg``) gives the plant the model's impulse: ``tau = 0.1`` s meets the targets
  nominally but only just (0.43 % / 0.497 %; 37 % of the perturbed plants), smaller ``tau``
  is worse in pitch (the held pulse couples into pitch); with ``int=model``, ``tau = 0.1`` s
  misses the ramp-end target (0.026 m) and ``tau = 0.02`` s the pitch one (0.86 %). No
  variant here meets the targets at ``Ts = 0.1`` s with margin.
* The depth step has no ramp part: every ramp-part variant flies it as the paper design
  (0 % / 3.73 s continuous, 0.041 % / 3.40 s at ``Ts = 0.1`` s); ``feedforward=True``
  overshoots it by 24.6 %.
"""

from __future__ import annotations

import sys
import warnings

import numpy as np

import mares_ea as ea
from mares_ea import mares

H = 0.01  # s, the simulation step
RAMP = (5.0, 20.0)  # s, the slope scenario's depth ramp


class Ref:
    """A sum of piecewise-linear components ``(times, left, right, tail slope)``."""

    def __init__(self, reference):
        self.parts = list(reference.components)

    def value(self, t: float, ramp_only: bool = False) -> float:
        total = 0.0
        for times, left, right, slope in self.parts:
            if t < times[0]:
                total += 0.0 if ramp_only else left[0]
                continue
            i = int(np.searchsorted(times, t, side="right")) - 1
            jumps = sum(r - lft for lft, r in zip(left[: i + 1], right[: i + 1], strict=True))
            if i + 1 < len(times):
                seg = right[i] + (left[i + 1] - right[i]) * (t - times[i]) / (
                    times[i + 1] - times[i]
                )
            else:
                seg = right[i] + slope * (t - times[i])
            total += seg - (jumps + left[0] if ramp_only else 0.0)
        return total


def references(scenario):
    refs = [Ref(scenario.reference[name]) for name in ("theta", "z")]

    def at(t, ramp_only=False):
        return np.array([r.value(t, ramp_only) for r in refs])

    return at


def run(design, scenario, variant="none", tau=None, integ="r", Ts=None, flown=None):
    """The outputs (theta, z) on the grid for one feedforward variant; ``flown``: the plant
    flown (augmented like the design's), the gain and feedforward stay the design's."""
    plant = design.plant
    E, K = plant.E, design.K
    n, nb = plant.A.shape[0], plant.base.n_states
    ff = ea.feedforward(design)
    S = np.block([[plant.A[:nb, :nb], plant.B[:nb]], [E[:, :nb], np.zeros((2, K.shape[0]))]])
    rhs = np.vstack([ff.N_x1, np.zeros((2, 2))])
    sol = np.linalg.pinv(S) @ rhs
    assert np.abs(S @ sol - rhs).max() < 1e-9
    F2 = sol[nb:] + K[:, :nb] @ sol[:nb]
    A, B = (plant if flown is None else flown).A, (plant if flown is None else flown).B
    at = references(scenario)
    N = round(scenario.t_final / H)
    eps = 1e-9 * H

    def deriv(s, r, rs, v, u_held):
        x, rm, vf = s[:n], s[n : n + 2], s[n + 2 :]
        dvf = np.zeros(2) if tau is None else (v - vf) / tau
        if tau is None:
            vf = v
        if variant == "none":
            uff, r_int = 0.0, r
        elif variant == "full":
            uff, r_int = ff.F0 @ r + ff.F1 @ v, r
        elif variant == "ramp":
            uff, r_int = ff.F0 @ rs + ff.F1 @ vf, r
        elif variant == "consistent":
            uff, r_int = ff.F0 @ rm + ff.F1 @ vf, r
        else:  # model
            uff = ff.F0 @ rm + ff.F1 @ vf + F2 @ dvf
            r_int = r if integ == "r" else r - rs + rm
        u = -K @ x + uff if u_held is None else u_held
        dx = A @ x + B @ u
        if Ts is None:
            dx[nb:] += r_int
        else:
            dx[nb:] = 0.0
        return np.concatenate([dx, vf, dvf]), uff, r_int, u

    per = None if Ts is None else round(Ts / H)
    s = np.zeros(n + 4)
    y = [E @ s[:n]]
    u_peak = np.zeros(B.shape[1])
    u_held = None
    for k in range(N):
        tk = k * H
        stages = [tk + eps, tk + H / 2, tk + H / 2, tk + H - eps]
        r = [at(t) for t in stages]
        rs = [at(t, True) for t in stages]
        v = (at(tk + H - eps, True) - at(tk + eps, True)) / (H - 2 * eps)
        if per is not None and k % per == 0:
            _, uff, r_int, _ = deriv(s, r[0], rs[0], v, None)
            if variant == "model-avg":
                # The model's command averaged over the coming period (the rate is constant
                # over it): the held command then gives the plant the model's impulse.
                rm0, vf0 = s[n : n + 2], s[n + 2 :]
                g = tau / Ts * (1.0 - np.exp(-Ts / tau))
                rm_avg = rm0 + v * Ts / 2 + (vf0 - v) * tau * (1.0 - g)
                vf_avg = v + (vf0 - v) * g
                a_avg = (v - vf0) * (1.0 - np.exp(-Ts / tau)) / Ts
                uff = ff.F0 @ rm_avg + ff.F1 @ vf_avg + F2 @ a_avg
            u_held = -K @ s[:n] + uff
            s[nb:n] += Ts * (r_int - E @ s[:n])
        k1, _, _, u = deriv(s, r[0], rs[0], v, u_held)
        u_peak = np.maximum(u_peak, abs(u))
        k2 = deriv(s + H / 2 * k1, r[1], rs[1], v, u_held)[0]
        k3 = deriv(s + H / 2 * k2, r[2], rs[2], v, u_held)[0]
        k4 = deriv(s + H * k3, r[3], rs[3], v, u_held)[0]
        s = s + H / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        y.append(E @ s[:n])
    t = np.arange(N + 1) * H
    return t, np.array(y), np.array([at(tt + eps) for tt in t]), u_peak


def overshoot(y, r, k):
    """The core's overshoot (%) of output ``k``: beyond the final value, in the direction of
    the last change, relative to it."""
    delta = r[-1, k] - r[0, k]
    return 100.0 * max(0.0, float(np.max(np.sign(delta) * (y[:, k] - r[-1, k])))) / abs(delta)


def slope_metrics(t, y, r, u_peak):
    e = r[:, 1] - y[:, 1]
    end = int(np.argmin(abs(t - RAMP[1])))
    on = (t >= RAMP[0] + 3.0) & (t <= RAMP[1])
    return abs(e[end]), float(abs(e[on]).max()), overshoot(y, r, 1), overshoot(y, r, 0), *u_peak[1:]


def step_metrics(t, y, r, u_peak):
    """Overshoot (%) and 2 % settling time (s, from the step at 1 s; the band's last entry
    interpolated between grid points, as the core does)."""
    band = 0.02 * abs(r[-1, 1] - r[0, 1])
    dev = abs(y[:, 1] - r[-1, 1])
    outside = np.nonzero(dev > band)[0]
    settle = 0.0
    if len(outside):
        i = outside[-1]
        settle = t[i] + H * (dev[i] - band) / (dev[i] - dev[i + 1]) - 1.0
    return overshoot(y, r, 1), settle


def robustness(design, slope, n_samples: int) -> None:
    """The variants on the plants of a fixed-gain sweep (nominal gain and feedforward)."""
    mc = ea.monte_carlo(
        design,
        mares.uncertainty(0.2),
        scenario="slope",
        n_samples=n_samples,
        seed=2026,
        feedforward=True,
    )
    flown = [design.plant.with_matrices(mc.plant(i).A, mc.plant(i).B) for i in range(n_samples)]
    # The model flies the sweep's runs: compare on its first sample.
    end, _, os_z, _, _, _ = slope_metrics(*run(design, slope, "full", flown=flown[0]))
    gap = max(
        abs(end - abs(mc.metrics["ramp_end_error_z"][0])),
        abs(os_z - mc.metrics["overshoot_z"][0]),
    )
    print(f"check: sample 0 of the sweep: metric gap {gap:.2e}")
    assert gap < 1e-6, gap
    print(
        f"\nFixed gain and nominal feedforward on {n_samples} plants of mares.uncertainty(0.2) "
        "(seed 2026): P(overshoot <= 0.5 %), P(all three targets), |e_z(20 s)| q50 / q95 m"
    )
    print(f"{'variant':<29} {'Ts':>4} {'P(z)':>5} {'P(th)':>5} {'P(all)':>6} {'q50':>7} {'q95':>7}")
    for name, variant, tau, integ, Ts in (
        ("full (feedforward=True)", "full", None, "r", None),
        ("ramp", "ramp", None, "r", None),
        ("model 0.05", "model", 0.05, "r", None),
        ("model 0.02 int=model", "model", 0.02, "model", None),
        ("model-avg 0.1", "model-avg", 0.1, "r", 0.1),
    ):
        m = np.array(
            [slope_metrics(*run(design, slope, variant, tau, integ, Ts, f))[:4] for f in flown]
        )
        ok_z, ok_th = m[:, 2] <= 0.5, m[:, 3] <= 0.5
        ok = ok_z & ok_th & (m[:, 0] <= 0.01) & (m[:, 1] <= 0.05)
        q = np.quantile(m[:, 0], [0.5, 0.95])
        print(
            f"{name:<29} {Ts or '-':>4} {ok_z.mean():5.2f} {ok_th.mean():5.2f} {ok.mean():6.2f} "
            f"{q[0]:7.4f} {q[1]:7.4f}"
        )


def main() -> None:
    n_samples = int(sys.argv[1]) if len(sys.argv) > 1 else 0
    warnings.simplefilter("ignore")
    design = mares.paper_design()
    slope, step = mares.scenario("slope"), mares.scenario("depth_step")
    # The model is the core's loop: compare on what the core flies.
    for Ts in (None, 0.1):
        for variant, flag in (("none", False), ("full", True)):
            _, y, _, _ = run(design, slope, variant, Ts=Ts)
            tr = ea.simulate(design, None, slope.reference, slope.t_final, Ts=Ts, feedforward=flag)
            gap = float(np.max(abs(y - tr.y)))
            print(f"check: {variant:<5} Ts={Ts}: max |y - simulate's y| = {gap:.2e}")
            assert gap < 1e-6, gap
    lam = np.linalg.eigvals(design.plant.A - design.plant.B @ design.K)
    slow = 1.0 / float(np.min(abs(lam.real)))
    rows = [
        ("paper (no feedforward)", "none", None, "r"),
        ("full (feedforward=True)", "full", None, "r"),
    ]
    rows.append(("ramp", "ramp", None, "r"))
    for tau in (0.25, slow, 2.0):
        rows.append((f"ramp+lag {tau:.3g}", "ramp", tau, "r"))
        rows.append((f"ramp+lag consistent {tau:.3g}", "consistent", tau, "r"))
    for tau in (0.02, 0.05, 0.1, 0.2, 0.5):
        rows.append((f"model {tau:g}", "model", tau, "r"))
        rows.append((f"model {tau:g} int=model", "model", tau, "model"))
    sampled_rows = [
        (
            f"model-avg {tau:g}{' int=model' if integ == 'model' else ''}",
            "model-avg",
            tau,
            integ,
        )
        for tau in (0.01, 0.02, 0.05, 0.1, 0.2)
        for integ in ("r", "model")
    ]
    print(f"(slowest closed-loop time constant {slow:.4f} s)")
    print(
        f"{'variant':<29} {'Ts':>4} {'ez(20)':>7} {'ez8-20':>7} {'OS z':>6} {'OS th':>6} "
        f"{'|Z|max':>6} {'|M|':>5} {'stepOS':>6} {'settl':>5}"
    )
    for Ts in (None, 0.1):
        for name, variant, tau, integ in rows + (sampled_rows if Ts else []):
            if Ts is not None and variant == "model" and tau < Ts:
                continue  # its command sampled at t_k is not the model's over the period
            end, ramp, os_z, os_th, z_pk, m_pk = slope_metrics(
                *run(design, slope, variant, tau, integ, Ts)
            )
            st_os, st_settle = step_metrics(*run(design, step, variant, tau, integ, Ts))
            print(
                f"{name:<29} {Ts or '-':>4} {end:7.4f} {ramp:7.4f} {os_z:6.3f} {os_th:6.3f} "
                f"{z_pk:6.0f} {m_pk:5.1f} {st_os:6.3f} {st_settle:5.2f}"
            )
    if n_samples:
        robustness(design, slope, n_samples)


if __name__ == "__main__":
    main()
