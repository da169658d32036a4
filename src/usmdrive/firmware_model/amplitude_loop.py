"""The modulator's amplitude control: pulse widths trimmed against the sensed voltages.

Between full feed-forwards the motor's load drifts (a warming stator detunes) and the
piezo voltages with it. Like a drive's amplitude control, :class:`AmplitudeLoop`
compares each group's settled voltage with its target and moves the pulse width by
the counts the amplitude still misses, within a band and an authority around the
feed-forward; where a trim cannot do (a phase or an amplitude too far off) it asks for
a fresh feed-forward instead.
"""

from __future__ import annotations

import cmath
import enum
import math
from collections.abc import Sequence

from usmdrive.params.firmware import FirmwareParams
from usmdrive.power.envelope import NARROW_FRACTION
from usmdrive.power.pwm import PwmRegisters

#: range of believable effects of one count, in counts of the ideal bridge's law: an
#: effect learned outside it is a reading disturbed by something else (the ceiling must
#: sit above what the motor's non-linear load makes near resonance, or the loop cannot
#: learn it and toggles between two widths)
GAIN_RANGE = (0.25, 8.0)
#: the band around the target is at least this share of what one count was seen to do,
#: above half a count, so a trimmed width does not toggle with its neighbour
BAND_PER_COUNT = 0.55


class Verdict(enum.Enum):
    """What the loop decided when it did not trim."""

    #: every group within its band: the registers stay
    HOLD = "hold"
    #: a group is off by more than a trim can correct: a full feed-forward is due
    REDO = "redo"


class AmplitudeLoop:
    """Per-group trims of the pulse widths, learning what one count does.

    What one count does is the ideal bridge's law (the fundamental follows
    ``sin(π w / N)``) until the loop has seen its own last correction act: the voltage
    does not follow the law in proportion (the motor's motional current is not linear
    in its voltage, and the dead-time diodes' share moves with the width), and a loop
    trusting the law toggles between two widths. It acts only when the amplitude is off
    by more than ``loop_hysteresis_counts`` of the law and more than half of what one
    count does, so the registers stay held and quiet stretches long. It stays within
    ``loop_authority`` of the feed-forward and leaves narrow pulses alone (there the law
    fails; the feed-forward searches them).

    Parameters
    ----------
    params : FirmwareParams
        The loop's settings (``loop_*``).
    """

    def __init__(self, params: FirmwareParams) -> None:
        self.hysteresis_counts = params.loop_hysteresis_counts
        self.authority = params.loop_authority
        self.redo = params.loop_redo
        self.phase_rad = math.radians(params.loop_phase_deg)
        self._phase_sin = math.sin(self.phase_rad)
        self.reset()

    def reset(self) -> None:
        """Nothing learned: one count does what the law says."""
        #: what one count of width did to each group's voltage, in counts of the law
        self._effect = [1.0] * 4
        #: the last correction per group (|V| before it, V; counts it moved), to learn from
        self._probe: list[tuple[float, int] | None] = [None] * 4
        #: registers last found in band, and per group (index, target V, lowest and
        #: highest |V / target| that needs nothing)
        self._bands: tuple[PwmRegisters, list[tuple[int, complex, float, float]]] | None
        self._bands = None

    def forget_probes(self) -> None:
        """A feed-forward moved the widths itself: its effect is not a trim's."""
        self._probe = [None] * 4

    def _in_band(self, held: PwmRegisters, volts: Sequence[complex]) -> bool:
        """The registers are the ones last found in band, and every group still is."""
        bands = self._bands
        if bands is None or bands[0] is not held:
            return False
        for k, target, lo, hi in bands[1]:
            ratio = volts[k] / target
            size = abs(ratio)
            if not (
                lo <= size <= hi and abs(ratio.imag) <= size * self._phase_sin and ratio.real > 0.0
            ):
                return False
        return True

    def correct(
        self,
        held: PwmRegisters,
        volts: Sequence[complex],
        targets: Sequence[complex],
        ff_widths: Sequence[int],
        open_groups: Sequence[bool],
        redo_spent: bool,
    ) -> list[int] | Verdict:
        """The widths to trim to, or what to do instead.

        Parameters
        ----------
        held : PwmRegisters
            The registers running now.
        volts : sequence of 4 complex
            Sensed piezo voltage phasors, V.
        targets : sequence of 4 complex
            The last full feed-forward's target phasors, V (0: not driven).
        ff_widths : sequence of 4 int
            The widths that feed-forward chose, counts.
        open_groups : sequence of 4 bool
            Groups whose current detection reads them open (left alone).
        redo_spent : bool
            A feed-forward was redone on this settled drive already and kept the
            registers: no further redo is asked for.

        Returns
        -------
        list of int or Verdict
            New widths per channel (counts); ``HOLD``; or ``REDO`` where a group's phase
            is ``loop_phase_deg`` off its target (the pulse centres are the
            feed-forward's to set), its amplitude ``loop_redo`` off, or a trim would
            leave the authority.
        """
        if self._in_band(held, volts):
            return Verdict.HOLD
        n = held.period_counts
        narrow = NARROW_FRACTION * n
        widths = [ch.width_counts(n) for ch in held.channels]
        changed = False
        inside = []
        for k, target in enumerate(targets):
            w, w_ff = widths[k], ff_widths[k]
            v = complex(volts[k])
            probe, self._probe[k] = self._probe[k], None
            if target == 0 or open_groups[k]:
                continue  # nothing to hold, or an open lead's voltage to chase
            ratio = v / target
            if abs(cmath.phase(ratio)) > self.phase_rad or abs(abs(ratio) - 1.0) > self.redo:
                # beyond a trim: the feed-forward is redone on the settled drive, once
                if not redo_spent:
                    return Verdict.REDO
                continue
            if min(w, w_ff) < narrow or w >= n // 2:
                inside.append((k, target, 1.0 - self.redo, 1.0 + self.redo))
                continue
            amplitude = abs(target)
            law = math.pi / n / math.tan(math.pi * w / n)  # relative change per count
            if probe is not None:
                v_before, counts = probe
                seen = (abs(v) - v_before) / amplitude / counts / law
                if GAIN_RANGE[0] <= seen <= GAIN_RANGE[1]:
                    self._effect[k] = seen
            per_count = self._effect[k] * law
            band = max(self.hysteresis_counts * law, BAND_PER_COUNT * per_count)  # relative
            missing = (amplitude - abs(v)) / amplitude  # relative
            s_ff = math.sin(math.pi * w_ff / n)
            lo = math.ceil(n / math.pi * math.asin(s_ff * (1.0 - self.authority)))
            hi = math.floor(n / math.pi * math.asin(min(1.0, s_ff * (1.0 + self.authority))))
            wanted = max(math.ceil(narrow), w + round(missing / per_count))
            w_new = min(hi, max(lo, wanted))
            if abs(missing) > band and w_new != w:
                self._probe[k] = (abs(v), w_new - w)
                widths[k] = int(w_new)
                changed = True
            elif abs(missing) > band and wanted != w and not redo_spent:
                return Verdict.REDO  # at the end of its authority
            else:
                inside.append((k, target, 1.0 - band, 1.0 + band))
        if not changed:
            self._bands = (held, inside)
            return Verdict.HOLD
        return widths
