"""The chain study's "what the figures show": every claim computed from the scenarios."""

from __future__ import annotations

import numpy as np

from swarm import config as cfg
from swarm.study.chain import (
    FIG_CHAIN,
    FIG_LATENCY,
    LATENCIES,
    LOSSES,
    PREDICT,
    STALE_AFTER,
    Scenario,
    ms,
    pct,
)
from swarm.study.chaintables import fmt


def ratio_word(x: float, tol: float = 0.005) -> str:
    """A per-depth factor ``x`` in words (level within ``tol``)."""
    if x > 1 + tol:
        return f"grow by a factor {x:.3f} per depth"
    if x < 1 - tol:
        return f"shrink by a factor {x:.3f} per depth (grow by {1 / x:.3f} towards the leader)"
    return f"stay about level (factor {x:.3f} per depth)"


def findings(sc: dict[tuple, Scenario], n_seeds: int, fast: dict[tuple, np.ndarray]) -> list[str]:
    """The 'what the figures show' text; every claim is computed from the scenarios."""
    N = FIG_CHAIN
    L: list[str] = []
    w = L.append
    deep = N - 1
    hi, worst_loss = max(LATENCIES), max(LOSSES)

    def med(a) -> float:
        return float(np.median(a))

    def at(lat, loss, pred, n=N) -> Scenario:
        return sc[(n, lat, loss, pred)]

    def onoff(pred: bool) -> str:
        return "on" if pred else "off"

    # -- ideal links
    base = at(0.0, 0.0, False)
    r = np.median(base.rms, axis=0)
    w(f"- **No impairment.** With ideal links (0 ms, no loss) the chain of {N} has tail RMS "
      f"{fmt(r[0])} m at depth 1 and {fmt(r[-1])} m at depth {deep}: errors "
      f"{ratio_word(med(base.amp))}. That is the IOL law's tracking error against a leader that "
      "keeps turning, with no impairment and no noise: the floor the other scenarios add to. "
      f"The robots tick phased as in `swarm launch` (a follower {1e3 * cfg.PHASE_STEP:g} ms after "
      "its leaders within the period, `phase_step`), so even an ideal link delivers data that "
      "old; with `phase_step = 0` every follower would act on its leaders' state of the same "
      "instant.")
    if np.array_equal(at(0.0, 0.0, False).rms, at(0.0, 0.0, True).rms):
        w("  With zero latency and no loss every sample is this tick's, prediction has nothing to "
          "bridge, and the runs with prediction on and off are identical.")

    # -- latency, no loss (figure 1)
    for pred in PREDICT:
        parts = []
        for lat in LATENCIES[1:]:
            s = at(lat, 0.0, pred)
            rr = np.median(s.rms, axis=0)
            parts.append(f"at {ms(lat)} the tail RMS goes from {fmt(rr[0])} m (depth 1) to "
                         f"{fmt(rr[-1])} m (depth {deep}), errors {ratio_word(med(s.amp))}")
        w(f"- **Latency, no loss, prediction {onoff(pred)}** (figure 1): " + "; ".join(parts) + ".")
    lat_lin = [med(at(lat, 0.0, False).rms[:, 0]) for lat in LATENCIES[1:]]
    per_s = [v / lat for v, lat in zip(lat_lin, LATENCIES[1:], strict=True)]
    prop = max(per_s) / min(per_s) < 1.15
    w(f"  Without prediction the error is {'roughly' if prop else 'not'} proportional to the "
      "latency: depth 1 has "
      + ", ".join(f"{fmt(v)} m at {ms(lat)}" for v, lat in zip(lat_lin, LATENCIES[1:], strict=True))
      + f" ({fmt(lat_lin[-1] / LATENCIES[-1])} m per second of latency at {ms(hi)}, "
      f"{fmt(lat_lin[0] / LATENCIES[1])} at {ms(LATENCIES[1])}).")

    # -- where the growth happens
    s = at(hi, 0.0, False)
    steps = np.median(s.steps, axis=0)
    k_max = int(np.argmax(steps))
    w(f"- **Where the growth happens.** The per-step ratios are far from uniform: for "
      f"{s.label} the largest step is depth {k_max + 1} -> {k_max + 2} (x{steps[k_max]:.2f}), "
      f"the smallest x{np.min(steps):.2f}, and {int(np.sum(steps < 1))} of {len(steps)} steps "
      f"are below 1. Over the `l-l` depths alone (2 to {deep}) the factor is "
      f"{med(s.amp_ll):.3f}, against {med(s.amp):.3f} over all depths, so "
      + ("much of the growth is the step from the `l-phi` robot to the first `l-l` robot."
         if steps[0] > max(steps[1:]) else "the growth is spread along the `l-l` part.")
      + " The geometric mean over all steps equals `(e_deepest / e_1)^(1 / (depths - 1))`: it "
      "summarises end-to-end growth, not any single step.")

    # -- prediction
    impaired = [(lat, loss) for lat in LATENCIES[1:] for loss in LOSSES]
    better_all = [(lat, loss) for lat, loss in impaired
                  if np.all(np.median(at(lat, loss, False).rms, axis=0)
                            > np.median(at(lat, loss, True).rms, axis=0))]
    off, on = at(hi, 0.0, False), at(hi, 0.0, True)
    gain = np.median(off.rms, axis=0) / np.median(on.rms, axis=0)
    w(f"- **What prediction buys.** With latency, prediction lowers the median tail RMS at every "
      f"depth in {len(better_all)} of {len(impaired)} scenarios (latency > 0, any loss). At "
      f"{ms(hi)} without loss it lowers it {gain[0]:.0f}-fold at depth 1 and {gain[-1]:.0f}-fold "
      f"at depth {deep} ({fmt(med(off.rms[:, -1]))} -> {fmt(med(on.rms[:, -1]))} m). "
      + ("Because it removes much more of the error near the head than at the tail, the "
         f"*relative* growth per depth is steeper with prediction ({med(on.amp):.3f} against "
         f"{med(off.amp):.3f} without), although every robot is better off: a factor per "
         "depth compares robots with each other, not scenarios." if med(on.amp) > med(off.amp)
         and gain[0] > gain[-1] else
         f"The per-depth factor is {med(on.amp):.3f} with prediction and {med(off.amp):.3f} "
         "without.")
      + " Prediction holds each leader's reported inputs over the sample's age; that is exact "
      "only while those inputs stay constant. The leader `r1` follows a smooth profile, while "
      "each follower's inputs also carry its own corrections, which is consistent with the "
      "prediction residual growing down the chain.")
    g_loss = (med(at(hi, worst_loss, False).rms[:, -1])
              / med(at(hi, worst_loss, True).rms[:, -1]))
    w(f"  With {pct(worst_loss)} bursty loss on top of {ms(hi)} its benefit at depth {deep} "
      f"{'shrinks' if g_loss < gain[-1] else 'changes'} from {gain[-1]:.1f}-fold to "
      f"{g_loss:.1f}-fold; during a burst the prediction horizon is the burst's length plus "
      "the latency, and the held inputs are wrong for longer.")

    # -- loss at fixed latency (figure 2)
    parts = []
    for pred in PREDICT:
        sub = [f"{fmt(med(at(FIG_LATENCY, loss, pred).rms[:, -1]))} m at {pct(loss)}"
               for loss in LOSSES]
        f0 = med(at(FIG_LATENCY, 0.0, pred).amp)
        f2 = med(at(FIG_LATENCY, worst_loss, pred).amp)
        parts.append(f"prediction {onoff(pred)}: depth-{deep} tail RMS {', '.join(sub)}; "
                     f"per-depth factor {f0:.3f} without loss and {f2:.3f} with "
                     f"{pct(worst_loss)}")
    trend = []
    for pred in PREDICT:
        m = [med(at(FIG_LATENCY, loss, pred).rms[:, -1]) for loss in LOSSES]
        s_hi = at(FIG_LATENCY, worst_loss, pred).rms[:, -1]
        if np.all(np.diff(m) > 0):
            trend.append(f"with prediction {onoff(pred)} it rises with every step of loss")
        else:
            trend.append(f"with prediction {onoff(pred)} it does not rise at every step (at "
                         f"{pct(worst_loss)} the seeds range from {fmt(float(np.min(s_hi)))} to "
                         f"{fmt(float(np.max(s_hi)))} m)")
    w(f"- **Bursty loss at {ms(FIG_LATENCY)}** (figure 2), medians over {n_seeds} seeds: "
      + "; ".join(parts) + ". For the deepest robot, " + "; ".join(trend) + ". A lost sample "
      "means acting on older data: loss adds a random extra delay on top of the latency.")
    lossy = [k for k in sc if k[0] == N and k[2] > 0]
    kspread = max(lossy, key=lambda k: np.max(sc[k].rms[:, -1]) / np.min(sc[k].rms[:, -1]))
    spread = float(np.max(sc[kspread].rms[:, -1]) / np.min(sc[kspread].rms[:, -1]))
    flat = max(float(np.max(np.ptp(sc[k].rms, axis=0))) for k in sc if k[2] == 0)
    w(f"  Seeds drive only the loss draws (no sensor noise, no jitter). Across seeds the "
      f"deepest robot's tail RMS varies by up to a factor {spread:.2f} ({sc[kspread].label}); "
      + ("without loss all seeds give identical runs."
         if flat == 0 else f"without loss the largest spread is {flat:.2g} m."))

    # -- peaks, transients and excursions (figures 3 and 5)
    p = at(0.0, 0.0, False)
    pk = np.median(p.peak, axis=0)
    init = float(np.median(p.initial[:, -1]))
    w(f"- **Peaks** (figure 3). Over the whole run the peak is mostly the start-up: followers "
      f"start 0.3 m off their slots, which is an initial distance error of {fmt(init)} m for "
      f"the deeper `l-l` robots. With ideal links the whole-run peak is {fmt(pk[0])} m at depth "
      f"1 and {fmt(pk[-1])} m at depth {deep}: the start-up transient does not grow down the "
      f"chain (factor {med(p.amp_peak):.3f} per depth).")
    over = [s for k, s in sc.items() if k[0] == N
            and med(s.peak[:, -1]) > 1.1 * med(s.initial[:, -1])]
    if over:
        big = max(over, key=lambda s: med(s.peak[:, -1]))
        n_pred = sum(s.predict for s in over)
        w(f"  In {len(over)} of {len(LATENCIES) * len(LOSSES) * len(PREDICT)} scenarios, "
          f"{n_pred} of them with prediction, the deepest robot overshoots its start-up error "
          f"by more than 10 % (largest: {fmt(med(big.peak[:, -1]))} m, {big.label}): "
          + ", ".join(f"{ms(s.latency)}/{pct(s.loss)}/prediction {onoff(s.predict)}"
                      for s in over)
          + f". In {sum(int(np.argmax(np.median(s.peak, axis=0))) == deep - 1 for s in over)} "
          "of them the deepest robot has the largest whole-run peak of the chain. This is "
          "consistent with the start-up (figure 5): the leaders' inputs change fast while "
          "they converge, so holding them over the sample's age overshoots, and each robot "
          "adds its own overshoot to what it inherits.")
    else:
        w("  In no scenario does the deepest robot overshoot its start-up error by more than "
          "10 %.")
    parts = []
    for lat in LATENCIES[1:]:
        for pr in PREDICT:
            q = at(lat, 0.0, pr)
            parts.append(f"{ms(lat)}, prediction {onoff(pr)}: {fmt(med(q.peak_tail[:, 0]))} -> "
                         f"{fmt(med(q.peak_tail[:, -1]))} m (x{med(q.amp_peak_tail):.3f}/depth)")
    w("  Over the tail the peak reflects the impairment; without loss, depth 1 -> depth "
      f"{deep}: " + "; ".join(parts) + ".")
    q = at(hi, worst_loss, True)
    crest = np.median(q.peak_tail / q.rms, axis=0)
    q0 = at(hi, worst_loss, False)
    crest0 = np.median(q0.peak_tail / q0.rms, axis=0)
    w(f"  With {ms(hi)} and {pct(worst_loss)} loss the tail peak of the deepest robot is "
      f"{crest[-1]:.1f} times its tail RMS with prediction ({fmt(med(q.peak_tail[:, -1]))} m) "
      f"and {crest0[-1]:.1f} times without ({fmt(med(q0.peak_tail[:, -1]))} m); at depth 1 "
      f"the ratios are {crest[0]:.1f} and {crest0[0]:.1f}. "
      + ("With prediction the deep robots' errors come in intermittent excursions after "
         "bursts rather than as a steady lag (figure 5)." if crest[-1] > 1.5 * crest0[-1]
         else ""))

    if fast:
        w("  Figure 5 shows seed 0 at " + ms(hi) + ". The fast part of the error (its deviation "
          "from a 0.5 s moving average, RMS over the tail) goes from depth 1 to depth "
          f"{deep}: " + "; ".join(
              f"{fmt(v[0])} -> {fmt(v[-1])} m (loss {pct(k[2])}, prediction {onoff(k[3])})"
              for k, v in fast.items())
          + ". " + ("Without loss it stays small next to the tail RMS at every depth, so the "
                    "growth there is a slow lag, not an oscillation."
                    if all(np.all(v / np.median(sc[k].rms, axis=0) < 0.5)
                           for k, v in fast.items() if k[2] == 0)
                    else "Without loss, it reaches at least half the tail RMS at some depth: "
                    "part of the deep robots' error is a fast ripple."))

    # -- amplification over the grid (figure 4)
    chain_sc = [s for k, s in sc.items() if k[0] == N]
    worst = max(chain_sc, key=lambda s: med(s.amp))
    best = min(chain_sc, key=lambda s: med(s.amp))
    above = [s for s in chain_sc if med(s.amp) > 1.005]
    w(f"- **Amplification over the grid** (figure 4). For the chain of {N} the per-depth factor "
      f"ranges from {med(best.amp):.3f} ({best.label}) to {med(worst.amp):.3f} "
      f"({worst.label}); {len(above)} of {len(chain_sc)} scenarios have a factor above 1.005, "
      f"{sum(s.predict for s in above)} of them with prediction. The largest compounds to "
      f"x{med(worst.amp) ** (deep - 1):.0f} from depth 1 to {deep}, but from a small start: "
      f"{fmt(med(worst.rms[:, 0]))} -> {fmt(med(worst.rms[:, -1]))} m. In absolute terms the "
      "largest deepest-robot tail RMS is "
      + (lambda s: f"{fmt(med(s.rms[:, -1]))} m ({s.label}).")(
          max(chain_sc, key=lambda s: med(s.rms[:, -1]))))
    amp5 = {pred: [med(sc[(5, lat, loss, pred)].amp) for lat in LATENCIES for loss in LOSSES]
            for pred in PREDICT}
    amp10 = {pred: [med(at(lat, loss, pred).amp) for lat in LATENCIES for loss in LOSSES]
             for pred in PREDICT}
    w("  The chain of 5 averages over depths 1-4 only, where the `l-phi` -> `l-l` step weighs "
      "more: its factors run from "
      f"{min(min(v) for v in amp5.values()):.3f} to {max(max(v) for v in amp5.values()):.3f} "
      f"(chain 10: {min(min(v) for v in amp10.values()):.3f} to "
      f"{max(max(v) for v in amp10.values()):.3f}).")

    # -- chain 5 vs chain 10 prefix
    diffs = []
    for k, s5 in sc.items():
        if k[0] == 5 and (10,) + k[1:] in sc:
            s10 = sc[(10,) + k[1:]]
            m = s5.rms.shape[1]
            diffs += [float(np.max(np.abs(s5.rms - s10.rms[:, :m]))),
                      float(np.max(np.abs(s5.peak - s10.peak[:, :m])))]
    if diffs and max(diffs) == 0:
        w("- **Chain 5 is the head of chain 10.** In every scenario and seed the chain of 5 "
          "gives exactly the numbers of the first four followers of the chain of 10: data flow "
          "only down the chain (no robot reacts to the ones behind it) and each link's random "
          "stream is seeded by the robots' indices, so robots added at the tail change nothing "
          "ahead of them.")
    elif diffs:
        w(f"- **Chain 5 against the head of chain 10.** The chain of 5 differs from the first "
          f"four followers of the chain of 10 by up to {max(diffs):.2g} m (tail RMS or peak).")

    # -- braking, divergence
    brakes = [s for s in sc.values() if s.braking.sum() > 0]
    div = [s for s in sc.values() if s.diverged]
    age = max(float(np.nanmax(s.max_age)) for s in sc.values())
    w(f"- **Braking and divergence.** With `stale_after = {STALE_AFTER:g} s` "
      + (f"{len(brakes)} scenarios brake at some tick ({', '.join(s.label for s in brakes)})"
         if brakes else "no follower ever braked")
      + f"; the oldest leader data any follower acted on was {age:.2f} s old. "
      + (f"{len(div)} scenarios have diverged runs: {', '.join(s.label for s in div)}."
         if div else "No run diverged.")
      + (f" With the default `stale_after = {cfg.Link().stale_after:g} s` data that old would "
         "have made followers brake during the longest bursts, which this study leaves out."
         if age > cfg.Link().stale_after else ""))
    return L
