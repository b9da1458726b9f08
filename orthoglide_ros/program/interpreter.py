"""The RS-274 interpreter (pure): program text to a :class:`~orthoglide_ros.program.toolpath.Program`.

LinuxCNC semantics (docs/programs.md lists what is supported and where it deviates): start-up
modes G21 G17 G90 G91.1 G94 G64 G54; a block is executed in LinuxCNC's order (feed mode, F,
S, T, M6, spindle, coolant, dwell, plane, units, cutter compensation, tool length offset,
coordinate system, path control, distance modes, G28/G53, motion, stops); a line with axis
words and no motion G repeats the modal motion; the program ends at its first M2/M30.
Coordinates are program units relative to the active work offset; every step is SI in the
machine frame (m, m/s, s). Any problem is a :class:`ProgramError` with the file and line.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from orthoglide_ros.core.errors import ProgramError
from orthoglide_ros.core.kinematics import FloatArray
from orthoglide_ros.program import arcs
from orthoglide_ros.program.modal import (
    AXES, CENTRE_LETTERS, G_GROUPS, G_NOTICES, G_REFUSED, INCH, M_GROUPS, M_NOTICES, MM,
    ModalState, Plane, code_label,
)
from orthoglide_ros.program.reader import Block, read_block
from orthoglide_ros.program.settings import InterpreterSettings
from orthoglide_ros.program.toolpath import (
    ArcMove, Blending, Dwell, LinearMove, Notice, Program, ProgramStop, Source, Step,
)

_PLANES = {170: Plane.XY, 180: Plane.ZX, 190: Plane.YZ}
_NO_AXES = {'A', 'B', 'C', 'U', 'V', 'W'}
_ARC_WORDS = {'I', 'J', 'K', 'R'}


def interpret(text: str, file: str, settings: InterpreterSettings, start: FloatArray | None = None,
              block_delete: bool = True) -> Program:
    """Interpret a whole program; ``start`` is the tool position (m) before it (default: the
    isotropic point). ``block_delete``: skip the lines that start with '/'."""
    return Interpreter(file, settings, start, block_delete).run(text)


@dataclass(frozen=True)
class _Words:
    """One block's words sorted by kind: G and M codes (tenths), the other letters' values."""

    g: tuple[int, ...]
    m: tuple[int, ...]
    values: dict[str, float]

    def has(self, letters: str | set[str]) -> bool:
        return any(letter in self.values for letter in letters)


class Interpreter:
    """Executes blocks one at a time against the modal state, collecting the steps."""

    def __init__(self, file: str, settings: InterpreterSettings, start: FloatArray | None = None,
                 block_delete: bool = True) -> None:
        self._file = file
        self._settings = settings
        position = np.zeros(3) if start is None else np.asarray(start, dtype=np.float64).copy()
        self.state = ModalState(position=position)
        self._block_delete = block_delete
        self._steps: list[Step] = []
        self._source = Source(file, 0, '')

    def run(self, text: str) -> Program:
        end: Source | None = None
        for number, line in enumerate(text.split('\n'), 1):    # lines as editors count them
            block = read_block(self._file, number, line)
            if block is None or (block.deleted and self._block_delete):
                continue
            if self.execute(block):
                end = block.source
                break
        return Program(self._file, text, tuple(self._steps), end)

    # --- one block ----------------------------------------------------------------------------
    def _fail(self, reason: str) -> ProgramError:
        return ProgramError(self._source.file, self._source.line, reason)

    def execute(self, block: Block) -> bool:
        """Execute one block in LinuxCNC's order; True when it ends the program (M2/M30)."""
        self._source = block.source
        words = self._collect(block)
        g = set(words.g)
        state = self.state
        # feed mode, F
        if 930 in g or 940 in g:
            state.inverse_time = 930 in g
            state.feed = 0.0
        if 'F' in words.values and not state.inverse_time:
            state.feed = words.values['F'] * state.unit / 60.0
        # S, T, M6, spindle, coolant: accepted, not acted on
        for letter, what in (('S', 'spindle speed'), ('T', 'tool select')):
            if letter in words.values:
                self._notice(f'{what} ({letter}{words.values[letter]:g}): ignored')
        for code in sorted(words.m, key=lambda m: (m != 60, m)):
            if code in M_NOTICES:
                self._notice(M_NOTICES[code])
        # dwell
        if 40 in g:
            if 'P' not in words.values:
                raise self._fail('Dwell time missing with G4 (P, seconds)')
            self._steps.append(Dwell(self._source, words.values['P']))
        # plane, units, cutter compensation, tool length offset
        for code in g & set(_PLANES):
            state.plane = _PLANES[code]
        if 200 in g or 210 in g:
            state.unit = INCH if 200 in g else MM
        for code in sorted(g & {400, 430, 490, 970}):
            self._notice(G_NOTICES[code])
        # coordinate system, path control, distance modes
        for code in g & {540, 550, 560, 570, 580, 590}:
            state.coordinate_system = code // 10 - 54
        if 610 in g or 611 in g:
            state.exact_stop = True
        if 640 in g:
            state.exact_stop = False
            state.tolerance = words.values['P'] * state.unit if 'P' in words.values else None
        if 900 in g or 910 in g:
            state.absolute = 900 in g
        if 901 in g or 911 in g:
            state.arc_absolute = 901 in g
        # G28 / G53 / motion
        self._motion(words, g)
        # stops
        for code in words.m:
            if code in (0, 10, 600):
                self._steps.append(ProgramStop(self._source, optional=code == 10))
            elif code in (20, 300):
                return True
        return False

    def _collect(self, block: Block) -> _Words:
        """Sort the words; refuse unknown or repeated words and two codes of one modal group."""
        g: list[int] = []
        m: list[int] = []
        values: dict[str, float] = {}
        groups: dict[str, int] = {}
        for word in block.words:
            letter, value = word.letter, word.value
            if letter in 'GM':
                code = round(value * 10)
                if abs(value * 10 - code) > 1e-6 or value < 0:
                    raise self._fail(f'{letter} code out of range: {letter}{value:g}')
                table = G_GROUPS if letter == 'G' else M_GROUPS
                label = code_label(letter, code)
                if letter == 'G' and code in G_REFUSED:
                    raise self._fail(G_REFUSED[code])
                if code not in table:
                    kind = 'g' if letter == 'G' else 'm'
                    raise self._fail(f'Unknown {kind} code used: {label}')
                group = f'{letter} {table[code]}'
                if group in groups and not (letter == 'M' and {groups[group], code} <= {70, 80}):
                    raise self._fail(f'Two {letter} codes used from same modal group: '
                                     f'{code_label(letter, groups[group])} and {label}')
                groups[group] = code
                (g if letter == 'G' else m).append(code)
                continue
            if letter in _NO_AXES:
                raise self._fail(f'{letter} word: the machine has no {letter} axis (X, Y and Z only)')
            if letter not in 'FHIJKNPRSTXYZ':
                raise self._fail(f'Unknown word starting with {letter}')
            if letter in values:
                raise self._fail(f'Multiple {letter} words on one line')
            values[letter] = value
        words = _Words(tuple(g), tuple(m), values)
        self._check_words(words)
        return words

    def _check_words(self, words: _Words) -> None:
        """Words that only make sense with some codes (LinuxCNC's check_other_codes)."""
        g, values = set(words.g), words.values
        for letter in 'FST':
            if letter in values and values[letter] < 0:
                raise self._fail(f'Negative {letter} word used')
        if 'P' in values and values['P'] < 0:
            raise self._fail('Negative p word used')
        motion = next((code for code in words.g if G_GROUPS[code] == 'motion'), self.state.motion)
        arc = motion in (20, 30) and 280 not in g
        if words.has(_ARC_WORDS) and not arc:
            letter = next(letter for letter in 'IJKR' if letter in values)
            raise self._fail(f'{letter} word with no G2 or G3 to use it')
        if 'P' in values and not (g & {40, 640} or arc):
            raise self._fail('P word with no G4, G64, G2 or G3 to use it')
        if 'H' in values and 430 not in g:
            raise self._fail('H word with no G43')
        if len(g & {40, 280, 530}) > 1:
            raise self._fail('Two g codes used from same modal group: non-modal (G4, G28, G53)')

    def _notice(self, message: str) -> None:
        self._steps.append(Notice(self._source, message))

    # --- motion -------------------------------------------------------------------------------
    def _motion(self, words: _Words, g: set[int]) -> None:
        state = self.state
        block_motion = [code for code in words.g if G_GROUPS[code] == 'motion']
        if block_motion:
            state.motion = 800 if block_motion[0] == 800 else block_motion[0]
            if block_motion[0] == 800:
                self._notice(G_NOTICES[800])
        has_axes = words.has(AXES)
        if 280 in g:
            if block_motion and has_axes:
                raise self._fail('Cannot use two g codes that both use axis values (G28 and '
                                 f'{code_label("G", block_motion[0])})')
            self._home(words)
            return
        machine = 530 in g
        if machine:
            if state.motion not in (0, 10):
                raise self._fail('Must use G0 or G1 with G53')
            if not state.absolute:
                raise self._fail('Cannot use G53 incremental')
        arc = state.motion in (20, 30)
        if not (has_axes or (arc and words.has(_ARC_WORDS))):
            return
        if state.motion == 800:
            raise self._fail('Cannot use axis values without a g code that uses them')
        end = self._target(words, machine)
        if state.motion == 0:
            self._line(end, None)
        elif state.motion == 10:
            self._line(end, self._feed(words, 'G1', float(np.linalg.norm(end - state.position))))
        else:
            self._arc(words, end, clockwise=state.motion == 20)

    def _target(self, words: _Words, machine: bool) -> FloatArray:
        """The block's end point (m, machine frame): absolute, incremental or G53 coordinates."""
        state = self.state
        target = state.position.copy()
        origin = self._settings.work_offsets[state.coordinate_system]
        for axis, letter in enumerate(AXES):
            if letter not in words.values:
                continue
            value = words.values[letter] * state.unit
            if machine:
                target[axis] = value
            elif state.absolute:
                target[axis] = origin[axis] + value
            else:
                target[axis] += value
        return target

    def _blending(self) -> Blending:
        return Blending(exact_stop=self.state.exact_stop, tolerance=self.state.tolerance)

    def _feed(self, words: _Words, what: str, length: float) -> float:
        """The feed of a feed move, m/s: modal (G94) or the block's inverse time (G93)."""
        state = self.state
        if state.inverse_time:
            if 'F' not in words.values:
                raise self._fail(f'F word missing with inverse time {what} move')
            if words.values['F'] <= 0.0:
                raise self._fail(f'Cannot do {what} with zero feed rate')
            return length * words.values['F'] / 60.0
        if state.feed <= 0.0:
            kind = 'make arc' if what == 'arc' else f'do {what}'
            raise self._fail(f'Cannot {kind} with zero feed rate (no F word set yet)')
        return state.feed

    def _line(self, end: FloatArray, feed: float | None) -> None:
        self._steps.append(LinearMove(self._source, self.state.position.copy(), end, feed,
                                      self._blending()))
        self.state.position = end

    def _home(self, words: _Words) -> None:
        """G28: rapid through the point the axis words give (if any), then to the G28 position
        on those axes (all axes without words), as LinuxCNC."""
        home = self._settings.g28_position
        if words.has(AXES):
            self._line(self._target(words, machine=False), None)
        final = self.state.position.copy()
        for axis, letter in enumerate(AXES):
            if letter in words.values or not words.has(AXES):
                final[axis] = home[axis]
        self._line(final, None)

    def _arc(self, words: _Words, end: FloatArray, clockwise: bool) -> None:
        state = self.state
        plane, start, values = state.plane, state.position, words.values
        try:
            if 'R' in values:
                if words.has({'I', 'J', 'K'}):
                    raise arcs.ArcError('Mixed radius-ijk format for arc')
                centre = arcs.centre_from_radius(start, end, values['R'] * state.unit, clockwise,
                                                 plane)
            else:
                centre = self._centre(values, plane)
            arcs.check_radii(start, end, centre, plane)
            turns = values.get('P', 1.0)
            if turns != int(turns) or not 1 <= turns <= arcs.MAX_TURNS:
                raise arcs.ArcError(f'P word of an arc must be a whole number of turns from 1 to '
                                    f'{arcs.MAX_TURNS}, got {turns:g}')
            angle = arcs.sweep(start, end, centre, clockwise, plane, int(turns))
        except arcs.ArcError as error:
            raise self._fail(str(error)) from None
        move = ArcMove(self._source, start.copy(), end, arcs.centre_point(start, centre, plane),
                       plane.normal, angle, 0.0, self._blending())
        self._steps.append(replace(move, feed=self._feed(words, 'arc', move.length)))
        state.position = end

    def _centre(self, values: dict[str, float], plane: Plane) -> FloatArray:
        """The in-plane centre (m) from I/J/K: offsets from the start (G91.1) or absolute (G90.1)."""
        state = self.state
        first, second, normal = plane.value
        if CENTRE_LETTERS[normal] in values:
            raise arcs.ArcError(f'{CENTRE_LETTERS[normal]} word given for arc in '
                                f'{plane.label} plane')
        letters = (CENTRE_LETTERS[first], CENTRE_LETTERS[second])
        if not any(letter in values for letter in letters):
            raise arcs.ArcError(f'R, {letters[0]} and {letters[1]} words all missing for arc '
                                f'(G2/G3 needs a centre or a radius)')
        if state.arc_absolute:
            missing = [letter for letter in letters if letter not in values]
            if missing:
                raise arcs.ArcError(f'{missing[0]} word missing in absolute center arc (G90.1)')
            origin = self._settings.work_offsets[state.coordinate_system]
            return np.array([origin[first] + values[letters[0]] * state.unit,
                             origin[second] + values[letters[1]] * state.unit])
        start = arcs.in_plane(state.position, plane)
        return start + np.array([values.get(letters[0], 0.0), values.get(letters[1], 0.0)]) * state.unit
