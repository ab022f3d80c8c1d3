"""One ball through a physics-encoder policy without torch: the real-time controller's path.

:meth:`DrlPolicy.hit_estimate_from_fit <spinback.learning.policy.DrlPolicy>` of one ball
costs about 0.75 ms in torch and numpy, nearly all of it per-call overhead on arrays of one
row (the LSTM's 20 steps are 220,000 multiply-adds, tens of microseconds of arithmetic). This
module holds the same computation compiled (numba) for one ball:

* the physics prior of :func:`spinback.learning.prior.prior_of_fit`: the residuals of the
  frames against the fitted flight in noise units (clipped), validity and time channels, the
  last ``frames`` frames right-aligned, the fit's features;
* the encoder of :class:`~spinback.learning.encoder.PhysicsEncoder`: the LSTM over those
  frames, the head's gated correction of the fit's hit state, the agent's state (the LSTM's
  state and the standardised, clipped features);
* the actor, and the spin of its action (:func:`~spinback.learning.prior.spin_of_action`).

The weights are exported once into one float64 array (:class:`PolicyNet`, with an int64
table of where each matrix lies: a compiled call's argument types are then read in
microseconds, as those of a few arrays); the arithmetic is
float64 throughout, the inputs and features rounded to float32 first, as the torch path
feeds them to its float32 networks. So the result is the torch networks' computed in
float64 on the same inputs (equal to torch in float64 to ~1e-12), and differs from the
float32 torch path by float32's rounding (~1e-6 relative). Nothing is allocated per call:
the matrices are stored transposed, so that every inner loop runs over independent outputs
(vectorised without reordering a sum).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = ["PolicyNet", "paper_hit", "physics_hit", "physics_hit_held"]

FloatArray = NDArray[np.float64]

_RESIDUAL_CLIP = 10.0  # σ: prior._RESIDUAL_CLIP
_TIME_SCALE = 0.5  # s: prior._TIME_SCALE
_SIGMA_FLOOR = 1e-3  # rad/s: prior._SIGMA_FLOOR
_FEATURE_CLIP = 5.0  # standard deviations: PhysicsEncoder.agent_state's clamp
_CHANNELS = 5  # prior.INPUT_CHANNELS
_FEATURES = 13  # len(prior.FEATURE_NAMES)

# Slots of the layout table ``lay``; the dense layers follow, 4 slots each (in, out, offset
# of the (in, out) matrix, offset of the bias): the head's, then the actor's.
_L_HIDDEN, _L_CHANNELS, _L_IH, _L_HH, _L_B = 0, 1, 2, 3, 4
_L_TARGET, _L_GATE, _L_FEATURE, _L_CFG = 5, 6, 7, 8
_L_HEAD, _L_ACTOR, _L_FRAMES, _L_WIDEST = 9, 10, 11, 12
_L_LAYERS = 13
# The settings at lay[_L_CFG] in ``w``: y_hit m, the spin map's sigmas and floor rad/s, the
# fit's position σ (3) m.
_C_Y_HIT, _C_SIGMAS, _C_FLOOR, _C_SIGMA = 0, 1, 2, 3

_jit = numba.njit(cache=True, fastmath=False, error_model="numpy")


@dataclass(frozen=True)
class PolicyNet:
    """A policy's encoder and actor as one float64 array, with their scratch.

    Dense matrices are stored (in, out) (the transpose of torch's ``weight``), the LSTM's gate
    matrices (in, 4·hidden) in torch's gate order (input, forget, cell, output) with one bias
    (torch's two summed), so that every inner loop runs over independent outputs.

    Attributes:
        w: every weight, the standardisations (the head's target std and mean; the physics
            encoder's residual gate and the features' mean and std) and the settings (y_hit,
            then the spin map and σ, or the spin bound).
        lay: int64, where each lies in ``w`` (the ``_L_*`` slots, then 4 per dense layer).
        scratch: float64 work space (the LSTM state, gates, agent state, layer outputs, the
            LSTM's input frames, σ̂_ω, the filled positions).
        rows: (frames,) int64 work space (which frames the LSTM reads).
    """

    w: FloatArray
    lay: NDArray[np.int64]
    scratch: FloatArray
    rows: NDArray[np.int64]

    @classmethod
    def physics(
        cls,
        encoder: object,
        actor: object,
        *,
        y_hit: float,
        sigmas: float,
        floor: float,
        sigma: FloatArray,
    ) -> PolicyNet:
        """Export a :class:`~spinback.learning.encoder.PhysicsEncoder` and its
        :class:`~spinback.learning.agent.Actor` (the caller holds torch; nothing here imports
        it: the tensors are read through ``detach().double().numpy()``), with the policy's
        plane ``y_hit`` m, spin map (``sigmas``, ``floor`` rad/s) and the fit's position σ
        (3,) m."""
        return cls._export(
            encoder,
            actor,
            int(encoder.frames),  # type: ignore[attr-defined]
            [y_hit, sigmas, floor, *sigma],
            physics=True,
        )

    @classmethod
    def paper(
        cls, encoder: object, actor: object, *, frames: int, y_hit: float, spin_bound: float
    ) -> PolicyNet:
        """Export the paper's :class:`~spinback.learning.encoder.TrajectoryEncoder` (it reads
        ``frames`` positions) and its actor, with the plane ``y_hit`` m and the actor's
        ``spin_bound`` rad/s."""
        return cls._export(encoder, actor, frames, [y_hit, spin_bound], physics=False)

    @classmethod
    def _export(
        cls, encoder: object, actor: object, frames: int, settings: list[float], *, physics: bool
    ) -> PolicyNet:
        parts: list[FloatArray] = []
        size = 0

        def put(x: FloatArray) -> int:
            nonlocal size
            at = size
            flat = np.ascontiguousarray(x, dtype=np.float64).ravel()
            parts.append(flat)
            size += flat.size
            return at

        def arr(t: object) -> FloatArray:
            return t.detach().double().numpy()  # type: ignore[attr-defined]

        def dense(seq: object) -> list[int]:
            slots: list[int] = []
            for m in seq:  # type: ignore[attr-defined]
                if hasattr(m, "in_features"):
                    slots += [m.in_features, m.out_features, put(arr(m.weight).T), put(arr(m.bias))]
            return slots

        lstm = encoder.lstm  # type: ignore[attr-defined]
        if lstm.num_layers != 1 or lstm.bidirectional or not lstm.batch_first:
            raise ValueError("only a one-layer, one-way, batch-first LSTM is compiled")
        hidden, channels = int(lstm.hidden_size), int(lstm.input_size)
        if channels != (_CHANNELS if physics else 3):
            raise ValueError(f"an encoder of {channels} input channels is not compiled")
        lay = [0] * _L_LAYERS
        lay[_L_HIDDEN], lay[_L_CHANNELS], lay[_L_FRAMES] = hidden, channels, frames
        lay[_L_IH] = put(arr(lstm.weight_ih_l0).T)
        lay[_L_HH] = put(arr(lstm.weight_hh_l0).T)
        lay[_L_B] = put(arr(lstm.bias_ih_l0) + arr(lstm.bias_hh_l0))
        lay[_L_TARGET] = put(
            np.stack([arr(encoder.target_std), arr(encoder.target_mean)])  # type: ignore[attr-defined]
        )
        if physics:
            lay[_L_GATE] = put(arr(encoder.residual_gate))  # type: ignore[attr-defined]
            lay[_L_FEATURE] = put(
                np.stack([arr(encoder.feature_mean), arr(encoder.feature_std)])  # type: ignore[attr-defined]
            )
        lay[_L_CFG] = put(np.asarray(settings, dtype=np.float64))
        head = dense(encoder.head)  # type: ignore[attr-defined]
        act = dense(actor.net)  # type: ignore[attr-defined]
        lay[_L_HEAD], lay[_L_ACTOR] = len(head) // 4, len(act) // 4
        widest = max(hidden, *(head + act)[1::4])
        lay[_L_WIDEST] = widest
        return cls(
            w=np.concatenate(parts),
            lay=np.array(lay + head + act, dtype=np.int64),
            scratch=np.zeros(
                7 * hidden + _FEATURES + 2 * widest + frames * _CHANNELS + 3 + 3 * frames
            ),
            rows=np.zeros(frames, dtype=np.int64),
        )


@_jit
def _dense(w, lay, at, x, y, relu, tanh):
    """y[:out] = act(xᵀ W + b) for x[:in], the layer at ``lay[at:at + 4]``."""
    n_in, n_out, ow, ob = lay[at], lay[at + 1], lay[at + 2], lay[at + 3]
    # Views, so that the inner loops index from zero (a computed offset inside them makes
    # numba wrap negative indices there, and the loop is no longer vectorised).
    mat = w[ow : ow + n_in * n_out].reshape((n_in, n_out))
    bias = w[ob : ob + n_out]
    for o in range(n_out):
        y[o] = bias[o]
    for i in range(n_in):
        xi = x[i]
        for o in range(n_out):
            y[o] += mat[i, o] * xi
    if relu:
        for o in range(n_out):
            y[o] = max(y[o], 0.0)
    elif tanh:
        for o in range(n_out):
            y[o] = _tanh(y[o])


@_jit
def _sigmoid(x):
    return 1.0 / (1.0 + math.exp(-x))


@_jit
def _tanh(x):
    """tanh through exp: libm's tanh costs about three of its exp here, and this form is
    within ~3e-16 of it (absolute; ±1 at the ends, where exp over- or underflows)."""
    return 1.0 - 2.0 / (math.exp(2.0 * x) + 1.0)


@_jit
def _lstm(x, w, lay, h, c, gates):
    """The LSTM's final hidden state h (H,) over the frames x (frames, channels), from zero."""
    hidden, channels = lay[_L_HIDDEN], lay[_L_CHANNELS]
    g4 = 4 * hidden
    # Views (see _dense).
    w_ih = w[lay[_L_IH] : lay[_L_IH] + channels * g4].reshape((channels, g4))
    w_hh = w[lay[_L_HH] : lay[_L_HH] + hidden * g4].reshape((hidden, g4))
    bias = w[lay[_L_B] : lay[_L_B] + g4]
    for j in range(hidden):
        h[j] = 0.0
        c[j] = 0.0
    for t in range(x.shape[0]):
        for r in range(g4):
            gates[r] = bias[r]
        for i in range(channels):
            xi = x[t, i]
            for r in range(g4):
                gates[r] += w_ih[i, r] * xi
        for j in range(hidden):
            hj = h[j]
            for r in range(g4):
                gates[r] += w_hh[j, r] * hj
        for j in range(hidden):
            ig = _sigmoid(gates[j])
            fg = _sigmoid(gates[hidden + j])
            gg = _tanh(gates[2 * hidden + j])
            og = _sigmoid(gates[3 * hidden + j])
            c[j] = fg * c[j] + ig * gg
            h[j] = og * _tanh(c[j])


@_jit
def _encode(x, w, lay, h, c, gates, ys):
    """The LSTM over the input ``x``, then the head's layers (tanh between them) on its last
    state; returns the head's output (a view of ``ys``)."""
    _lstm(x, w, lay, h, c, gates)
    for j in range(h.shape[0]):
        ys[0, j] = h[j]
    layers = lay[_L_HEAD]
    for k in range(layers):
        _dense(w, lay, _L_LAYERS + 4 * k, ys[k % 2], ys[(k + 1) % 2], False, k < layers - 1)
    return ys[layers % 2]


@_jit
def _f32(x):
    """x rounded to float32, as the torch path hands its inputs to the networks."""
    return np.float64(np.float32(x))


@_jit
def _request_rows(positions, stamps, frames, rows):
    """rows ← the LSTM's frames of a request: its last ``frames`` up to the last valid one
    (``prior._last_frames``), −1 for the padding in front."""
    length = 1
    for j in range(positions.shape[0] - 1, -1, -1):
        if math.isfinite(stamps[j]) and math.isfinite(
            positions[j, 0] + positions[j, 1] + positions[j, 2]
        ):
            length = j + 1
            break
    for f in range(frames):
        rows[f] = length - frames + f if length - frames + f >= 0 else -1


@_jit
def _held_rows(held, n, frames, rows):
    """rows ← the last ``frames`` of the frames 0..n − 1 marked in ``held``, in order, −1 in
    front when there are fewer (the request of those frames, without building it)."""
    f = frames - 1
    for j in range(n - 1, -1, -1):
        if f < 0:
            break
        if held[j]:
            rows[f] = j
            f -= 1
    while f >= 0:
        rows[f] = -1
        f -= 1


@_jit
def physics_hit(positions, stamps, model, fit_hit, spin_std, usable, w, lay, scratch, rows, out):
    """The physics policy's hit estimate of one fitted ball (``hit_estimate_from_fit``).

    Args:
        positions: (K, 3) m, the fitted frames (a row with a NaN: dropped).
        stamps: (K,) s since the first frame (NaN: none).
        model: (K, 3) m, the fitted flight at the frames.
        fit_hit: (≥ 10,) the fit's hit: t s, p (3) m, v (3) m/s, ω (3) rad/s.
        spin_std: (3,) rad/s, the one-sigma uncertainty of the hit spin.
        usable: the fit converged and reaches the plane.
        w, lay, scratch, rows: a :class:`PolicyNet`'s (of a physics encoder).
        out: (10,) ← the hit estimate: t, p (3), v (3), ω (3) (the actor's spin).
    """
    _request_rows(positions, stamps, lay[_L_FRAMES], rows)
    _forward(positions, stamps, model, rows, fit_hit, spin_std, usable, w, lay, scratch, out)


@_jit
def physics_hit_held(
    frames, held, n, model, fit_hit, hit_cov, cov_ok, usable, w, lay, scratch, rows, out
):
    """:func:`physics_hit` of the frames a real-time controller holds, read in its buffers.

    Args:
        frames: (cap, 4) x, y, z m and t s since the first frame of each frame.
        held: (cap,) the frames of the request (nonzero), of frames 0..n − 1.
        n: frames in the buffer.
        model: (cap, 3) m, the fitted flight at each frame.
        fit_hit: (≥ 10,) the fit's hit: t, p, v, ω.
        hit_cov: (10, 10) the hit's covariance (t, p, v, ω); its spin block gives σ̂_ω.
        cov_ok: the covariance could be carried to the plane (else σ̂_ω = 0).
        usable, w, lay, scratch, rows, out: as :func:`physics_hit`'s.
    """
    _held_rows(held, n, lay[_L_FRAMES], rows)
    at = scratch.shape[0] - 3 * lay[_L_FRAMES] - 3
    spin_std = scratch[at : at + 3]
    for a in range(3):
        spin_std[a] = math.sqrt(max(hit_cov[7 + a, 7 + a], 0.0)) if cov_ok else 0.0
    _forward(
        frames[:, :3], frames[:, 3], model, rows, fit_hit, spin_std, usable, w, lay, scratch, out
    )


@_jit
def _forward(positions, stamps, model, rows, fit_hit, spin_std, usable, w, lay, scratch, out):
    """The prior's LSTM input of the frames ``rows`` (−1: padding), the encoder, the actor
    and the spin map → ``out`` (see :func:`physics_hit`)."""
    hidden, frames, widest = lay[_L_HIDDEN], lay[_L_FRAMES], lay[_L_WIDEST]
    cfg = lay[_L_CFG]
    n_state = hidden + _FEATURES
    h = scratch[0:hidden]
    c = scratch[hidden : 2 * hidden]
    gates = scratch[2 * hidden : 6 * hidden]
    state = scratch[6 * hidden : 6 * hidden + n_state]
    at = 6 * hidden + n_state
    ys = scratch[at : at + 2 * widest].reshape((2, widest))  # a layer's input and output
    at += 2 * widest
    x = scratch[at : at + frames * _CHANNELS].reshape((frames, _CHANNELS))
    # The LSTM's input (prior_of_fit): per frame the residual in noise units (clipped), the
    # validity and the time; float32 as the torch path's.
    for f in range(frames):
        j = rows[f]
        if j < 0:
            for q in range(_CHANNELS):
                x[f, q] = 0.0
            continue
        t = stamps[j]
        valid = math.isfinite(t)
        for a in range(3):
            valid = valid and math.isfinite(positions[j, a])
        for a in range(3):
            r = 0.0
            if valid:
                r = (positions[j, a] - model[j, a]) / w[cfg + _C_SIGMA + a]
                # np.clip, then np.nan_to_num: a NaN residual (no model there) counts zero.
                r = 0.0 if math.isnan(r) else min(max(r, -_RESIDUAL_CLIP), _RESIDUAL_CLIP)
            x[f, a] = _f32(r)
        x[f, 3] = 1.0 if valid else 0.0
        x[f, 4] = _f32(t / _TIME_SCALE) if valid else 0.0
    # The head's output: the predicted error of the fit's hit state.
    pred = _encode(x, w, lay, h, c, gates, ys)
    # The fit's hit state (hit_targets: x, z, vx, vy, vz, t) plus the head's gated correction
    # in SI units, where the fit is usable.
    est = (fit_hit[1], fit_hit[3], fit_hit[4], fit_hit[5], fit_hit[6], fit_hit[0])
    slot = (1, 3, 4, 5, 6, 0)  # where each lands in ``out``
    ts, gt = lay[_L_TARGET], lay[_L_GATE]
    for q in range(6):
        out[slot[q]] = est[q]
        if usable:
            out[slot[q]] += (pred[q] * w[ts + q] + w[ts + 6 + q]) * w[gt + q]
    out[2] = w[cfg + _C_Y_HIT]
    # The agent's state: the LSTM's state, then the fit's features (FEATURE_NAMES),
    # standardised and clipped.
    for j in range(hidden):
        state[j] = h[j]
    fm = lay[_L_FEATURE]
    for q in range(_FEATURES):
        if q < 5:
            v = est[q]
        elif q == 5:
            v = fit_hit[0]
        elif q < 9:
            v = fit_hit[7 + q - 6]
        elif q < 12:
            v = math.log(max(spin_std[q - 9], _SIGMA_FLOOR))
        else:
            v = 1.0 if usable else 0.0
        if not math.isfinite(v):
            v = 0.0
        z = (_f32(v) - w[fm + q]) / w[fm + _FEATURES + q]
        state[hidden + q] = min(max(z, -_FEATURE_CLIP), _FEATURE_CLIP)
    # The actor (ReLU between its layers, tanh after), and its spin.
    first = _L_LAYERS + 4 * lay[_L_HEAD]  # the actor's layers follow the head's
    layers = lay[_L_ACTOR]
    for k in range(layers):
        src = state if k == 0 else ys[k % 2]
        last = k == layers - 1
        _dense(w, lay, first + 4 * k, src, ys[(k + 1) % 2], not last, last)
    action = ys[layers % 2]
    sigmas, floor = w[cfg + _C_SIGMAS], w[cfg + _C_FLOOR]
    for a in range(3):
        out[7 + a] = fit_hit[7 + a] + (sigmas * spin_std[a] + floor) * action[a]


#: m, m, m/s: encoder.POSITION_REFERENCE, POSITION_SCALE, VELOCITY_SCALE (the paper's input).
_REF = (0.0, -1.0, 0.25)
_SCALE = (0.5, 0.5, 0.25)
_VSCALE = (2.0, 6.0, 2.0)


@_jit
def _present(positions, j):
    """Frame j is not dropped: no NaN in its row (fill_dropped's test)."""
    return not (
        math.isnan(positions[j, 0]) or math.isnan(positions[j, 1]) or math.isnan(positions[j, 2])
    )


@_jit
def paper_hit(positions, obs_dt, w, lay, scratch, out):
    """The paper encoder's hit estimate and its actor's spin for one ball (``hit_estimate``).

    Args:
        positions: (frames, 3) m, the first ``frames`` grid frames (NaN rows: none).
        obs_dt: s, the frame interval.
        w, lay, scratch: a :class:`PolicyNet`'s (of the paper's encoder).
        out: (10,) ← t, p (3), v (3), ω (3) (the actor's relative spin).

    Returns:
        False (``out`` untouched) where the numpy path raises instead: a wrong number of
        frames, an infinite coordinate, fewer than two valid frames.
    """
    hidden, frames, widest = lay[_L_HIDDEN], lay[_L_FRAMES], lay[_L_WIDEST]
    k = positions.shape[0]
    if k != frames:
        return False
    h = scratch[0:hidden]
    c = scratch[hidden : 2 * hidden]
    gates = scratch[2 * hidden : 6 * hidden]
    at = 6 * hidden + hidden + _FEATURES
    ys = scratch[at : at + 2 * widest].reshape((2, widest))
    at += 2 * widest
    x = scratch[at : at + frames * 3].reshape((frames, 3))
    p = scratch[scratch.shape[0] - 3 * frames :].reshape((frames, 3))
    # fill_dropped: a NaN row is interpolated between the valid frames around it, or
    # extrapolated along the two nearest at the ends.
    n_valid, first, second, last = 0, -1, -1, -1
    for j in range(k):
        ok = True
        for a in range(3):
            if math.isinf(positions[j, a]):
                return False
            ok = ok and not math.isnan(positions[j, a])
        if ok:
            n_valid += 1
            if first < 0:
                first = j
            elif second < 0:
                second = j
            last = j
    if n_valid < 2:
        return False
    before_last = -1
    for j in range(last - 1, -1, -1):
        if _present(positions, j):
            before_last = j
            break
    prev = -1
    for j in range(k):
        if _present(positions, j):
            prev = j
            for a in range(3):
                p[j, a] = positions[j, a]
            continue
        nxt = k
        for q in range(j + 1, k):
            if _present(positions, q):
                nxt = q
                break
        if prev < 0:
            lo, hi = first, second
        elif nxt >= k:
            lo, hi = before_last, last
        else:
            lo, hi = prev, nxt
        span = hi - lo if hi > lo else 1
        frac = (j - lo) / span
        for a in range(3):
            p[j, a] = positions[lo, a] + frac * (positions[hi, a] - positions[lo, a])
    # normalise_positions: the first position, then the frame-to-frame velocities (float32).
    for a in range(3):
        x[0, a] = _f32((p[0, a] - _REF[a]) / _SCALE[a])
    for j in range(1, k):
        for a in range(3):
            x[j, a] = _f32((p[j, a] - p[j - 1, a]) / (obs_dt * _VSCALE[a]))
    pred = _encode(x, w, lay, h, c, gates, ys)
    ts, cfg = lay[_L_TARGET], lay[_L_CFG]
    si = (0, 1, 2, 3, 4, 5)
    slot = (1, 3, 4, 5, 6, 0)  # x, z, vx, vy, vz, t → out
    for q in si:
        out[slot[q]] = pred[q] * w[ts + q] + w[ts + 6 + q]
    out[2] = w[cfg + _C_Y_HIT]
    first_actor = _L_LAYERS + 4 * lay[_L_HEAD]
    layers = lay[_L_ACTOR]
    for q in range(layers):
        src = h if q == 0 else ys[q % 2]
        last_layer = q == layers - 1
        _dense(w, lay, first_actor + 4 * q, src, ys[(q + 1) % 2], not last_layer, last_layer)
    action = ys[layers % 2]
    for a in range(3):
        out[7 + a] = action[a] * w[cfg + 1]
    return True
