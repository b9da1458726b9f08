"""Reading RS-274 text into blocks of words (no semantics yet): the lexer of the interpreter.

LinuxCNC's reading rules where they apply: letters are case-insensitive, spaces and tabs are
ignored outside comments (``G 1 X 1 0`` is ``G1 X10``), ``( ... )`` comments may not nest and
must close on their line, ``;`` comments to the end of the line, a ``/`` first on a line marks
a block that block delete skips, ``%`` alone on a line delimits the program. Parameters and
expressions (``#``, ``[ ]``) and O-words (subroutines, loops) are refused: this interpreter
has no variables. Every failure is a :class:`ProgramError` naming the file and the line.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

from orthoglide_ros.core.errors import ProgramError
from orthoglide_ros.program.toolpath import Source

# Longest line read (LinuxCNC: LINELEN 255); bounds the work on hostile input.
MAX_LINE_LENGTH = 256
# Largest magnitude of a number (program units): beyond it a value is a typo or garbage, and
# huge values would overflow the geometry (1e6 mm = 1 km).
MAX_NUMBER = 1.0e6

_NUMBER = re.compile(r'[+-]?(\d+\.?\d*|\.\d+)')
WORD_LETTERS = frozenset('ABCDEFGHIJKLMNPQRSTUVWXYZ')


@dataclass(frozen=True)
class Word:
    """One word: its upper-case letter and value as written (program units)."""

    letter: str
    value: float


@dataclass(frozen=True)
class Block:
    """One line of a program: its words in order, and whether block delete applies."""

    source: Source
    words: tuple[Word, ...]
    deleted: bool          # starts with '/': skipped while the block-delete switch is on
    comment: str | None    # the last comment of the line (LinuxCNC's MSG, not acted on)


def read_block(file: str, number: int, line: str) -> Block | None:
    """Read one line (``number`` 1-based, as in the Source); None for a ``%`` line."""
    source = Source(file, number, line.strip())

    def fail(reason: str) -> ProgramError:
        return ProgramError(file, number, reason)

    if len(line) > MAX_LINE_LENGTH:
        raise fail(f'Command too long (more than {MAX_LINE_LENGTH} characters)')
    stripped = line.strip()
    if stripped.startswith('%'):
        if stripped.strip('%').strip():
            raise fail('text after % on the same line')
        return None
    deleted = stripped.startswith('/')
    body, comment = _strip_comments(stripped[1:] if deleted else stripped, fail)
    compact = ''.join(body.split()).upper()
    words: list[Word] = []
    position = 0
    while position < len(compact):
        letter = compact[position]
        if letter == '#':
            raise fail('parameters (#) are not supported: this interpreter has no variables')
        if letter in '[]':
            raise fail('expressions ([ ]) are not supported')
        if letter == 'O':
            raise fail('O-words (subroutines, loops, conditionals) are not supported')
        if letter not in WORD_LETTERS:
            raise fail(f'Bad character used: {letter!r}')
        match = _NUMBER.match(compact, position + 1)
        if match is None:
            following = compact[position + 1:position + 2]
            if following == '#':
                raise fail(f'{letter} word: parameters (#) are not supported')
            if following == '[':
                raise fail(f'{letter} word: expressions ([ ]) are not supported')
            raise fail(f'Bad number format: {letter} word without a number')
        value = float(match.group())
        if not math.isfinite(value) or abs(value) > MAX_NUMBER:
            raise fail(f'{letter} word: {match.group()} is too large (at most {MAX_NUMBER:g})')
        words.append(Word(letter, value))
        position = match.end()
    return Block(source, tuple(words), deleted, comment)


def _strip_comments(line: str, fail) -> tuple[str, str | None]:
    """The line without its comments, and the last comment's text."""
    parts: list[str] = []
    comment: str | None = None
    position = 0
    while position < len(line):
        char = line[position]
        if char == ';':
            comment = line[position + 1:].strip()
            break
        if char == '(':
            close = line.find(')', position + 1)
            if close < 0:
                raise fail('Unclosed comment found')
            inner = line[position + 1:close]
            if '(' in inner:
                raise fail('Nested comment found')
            comment = inner.strip()
            position = close + 1
            continue
        if char == ')':
            raise fail('Bad character used: ")" without "("')
        parts.append(char)
        position += 1
    return ''.join(parts), comment
