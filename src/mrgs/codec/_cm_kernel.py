"""Compiled kernels of the ``mrgs-cm`` context-modelling coder (numba).

A binary adaptive range coder (the LZMA range coder: 12-bit probabilities,
shift-5 adaptation, carries through a cached byte) codes a grid of at most 4
symbols in raster order, in two levels:

1. at the top of each row of ``B×B`` blocks, a flag per block: its symbol if
   the block is uniform, ``K`` if it is mixed, with the flags of its W, NW, N
   and NE blocks as context;
2. every cell of a mixed block, with the causal context of the seed's
   6-neighbourhood (W, WW, NW, N, NE, NN; out-of-grid cells read as symbol 0),
   ``4**6`` contexts.

Uniform areas, most of a map, so cost one decision per block instead of one per
cell. A symbol ``s`` is binarised as ``s != c`` (``c``, the candidate, is the
W neighbour) and, if so, by its rank among the other symbols in unary, each
decision with its own adaptive probability per context, so most cells and
flags cost one binary decision. The model is the one of
:func:`mrgs.codec.entropy.conditional_entropy_bytes` plus the block flags,
so the code size lands at (or, thanks to the flags, below) that bound.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba as nb
import numpy as np

__all__ = ["cm_decode", "cm_encode"]

_TOP = 1 << 24
_PBITS = 12
_PONE = 1 << _PBITS
_SHIFT = 5
_STRIDE = 8
_NCTX = 1 << 12

_F = TypeVar("_F", bound=Callable[..., Any])


def _jit(fn: _F) -> _F:
    """Compile ``fn`` with numba (cached on disk, no bounds checks, GIL released)."""
    return cast(_F, nb.njit(cache=True, nogil=True, boundscheck=False)(fn))


def _inl(fn: _F) -> _F:
    """:func:`_jit`, and inline ``fn`` into its callers at the numba IR level."""
    return cast(_F, nb.njit(cache=True, nogil=True, boundscheck=False, inline="always")(fn))


@_inl
def _shift_out(low: Any, rng: Any, cache: Any, csize: Any, out: Any, pos: Any, top: Any) -> Any:
    """LZMA's ``ShiftLow`` until ``rng >= top``, ``rng`` growing a byte per shift.

    The whole loop is the helper, not one shift: with a single ``ShiftLow`` factored
    out (and inlined) numba compiles the encoder's hot loop twice as slow (measured:
    CPU time x1.8-2.1 on the seed's grids); this form costs nothing.
    """
    while rng < top:
        rng <<= 8
        if low < 0xFF000000 or low >= (1 << 32):
            carry = low >> 32
            temp = cache
            while True:
                if pos < out.shape[0]:
                    out[pos] = (temp + carry) & 0xFF
                pos += 1
                temp = 0xFF
                csize -= 1
                if csize == 0:
                    break
            cache = (low >> 24) & 0xFF
        csize += 1
        low = (low & 0x00FFFFFF) << 8
    return low, rng, cache, csize, pos


@_inl
def _enc_bit(probs: Any, i: Any, bit: Any, low: Any, rng: Any, cache: Any, csize: Any,
             out: Any, pos: Any) -> Any:
    """Code one binary decision; shifting bytes out as in LZMA's ``ShiftLow``."""
    p = np.int64(probs[i])
    bound = (rng >> _PBITS) * p
    if bit:
        low += bound
        rng -= bound
        probs[i] = p - (p >> _SHIFT)
    else:
        rng = bound
        probs[i] = p + ((_PONE - p) >> _SHIFT)
    return _shift_out(low, rng, cache, csize, out, pos, _TOP)


@_inl
def _enc_rank(probs: Any, base: Any, s: Any, cand: Any, n: Any, low: Any, rng: Any,
              cache: Any, csize: Any, out: Any, pos: Any) -> Any:
    """Code the rank of ``s != cand`` among the other ``n - 1`` symbols, in unary."""
    j = 1
    t = 0
    while j < n - 1:
        if t == cand:
            t += 1
        bit = 0 if t == s else 1
        low, rng, cache, csize, pos = _enc_bit(probs, base + j, bit, low, rng, cache, csize,
                                               out, pos)
        if not bit:
            break
        t += 1
        j += 1
    return low, rng, cache, csize, pos


@_inl
def _enc_sym(probs: Any, base: Any, s: Any, cand: Any, n: Any, low: Any, rng: Any,
             cache: Any, csize: Any, out: Any, pos: Any) -> Any:
    """Code symbol ``s < n`` as ``s != cand``, then its rank among the rest in unary."""
    bit = 0 if s == cand else 1
    low, rng, cache, csize, pos = _enc_bit(probs, base, bit, low, rng, cache, csize, out, pos)
    if bit:
        return _enc_rank(probs, base, s, cand, n, low, rng, cache, csize, out, pos)
    return low, rng, cache, csize, pos


@_inl
def _dec_bit(probs: Any, i: Any, code: Any, rng: Any, inp: Any, pos: Any) -> Any:
    """Decode one binary decision (branch-free on the result)."""
    p = np.int64(probs[i])
    bound = (rng >> _PBITS) * p
    bit = np.int64(code >= bound)
    m = -bit
    code -= bound & m
    rng = (bound & ~m) | ((rng - bound) & m)
    probs[i] = p + (((_PONE - p) >> _SHIFT) & ~m) - ((p >> _SHIFT) & m)
    while rng < _TOP:
        rng <<= 8
        b = np.int64(inp[pos]) if pos < inp.shape[0] else 0
        code = ((code << 8) | b) & 0xFFFFFFFF
        pos += 1
    return bit, code, rng, pos


@_inl
def _dec_rank(probs: Any, base: Any, cand: Any, n: Any, code: Any, rng: Any, inp: Any,
              pos: Any) -> Any:
    """Inverse of :func:`_enc_rank`."""
    j = 1
    t = 0
    while True:
        if t == cand:
            t += 1
        if j == n - 1:
            break
        bit, code, rng, pos = _dec_bit(probs, base + j, code, rng, inp, pos)
        if not bit:
            break
        t += 1
        j += 1
    return t, code, rng, pos


@_inl
def _dec_sym(probs: Any, base: Any, cand: Any, n: Any, code: Any, rng: Any, inp: Any,
             pos: Any) -> Any:
    """Inverse of :func:`_enc_sym`."""
    bit, code, rng, pos = _dec_bit(probs, base, code, rng, inp, pos)
    if bit:
        return _dec_rank(probs, base, cand, n, code, rng, inp, pos)
    return cand, code, rng, pos


@_inl
def _cell_ctx_lut(g: Any, lut: Any, y: Any, x: Any) -> Any:
    """:func:`_cell_ctx` of a byte grid read through ``lut``."""
    xx = x + 2
    return (np.int64(lut[g[y + 2, xx - 1]]) | (np.int64(lut[g[y + 2, xx - 2]]) << 2)
            | (np.int64(lut[g[y + 1, xx - 1]]) << 4) | (np.int64(lut[g[y + 1, xx]]) << 6)
            | (np.int64(lut[g[y + 1, xx + 1]]) << 8) | (np.int64(lut[g[y, xx]]) << 10))


@_inl
def _cell_ctx(g: Any, y: Any, x: Any) -> Any:
    """6-neighbour context of padded grid ``g`` (2 rows/cols of padding)."""
    xx = x + 2
    return (np.int64(g[y + 2, xx - 1]) | (np.int64(g[y + 2, xx - 2]) << 2)
            | (np.int64(g[y + 1, xx - 1]) << 4) | (np.int64(g[y + 1, xx]) << 6)
            | (np.int64(g[y + 1, xx + 1]) << 8) | (np.int64(g[y, xx]) << 10))


@_jit
def _flush(low: int, cache: int, csize: int, out: Any, pos: int) -> int:
    """Shift the last 5 bytes out (LZMA's encoder flush)."""
    # rng = 1 grows to 2**40 in exactly five byte shifts
    end: int = _shift_out(low, 1, cache, csize, out, pos, 1 << 40)[4]
    return end


@_jit
def _block_flags(grid: Any, lut: Any, k: int, bs: int) -> Any:
    """Flag of every ``bs×bs`` block of the inner grid: its symbol if uniform, else ``k``."""
    h = grid.shape[0] - 2
    w = grid.shape[1] - 4
    nbx = (w + bs - 1) // bs
    flags = np.empty(((h + bs - 1) // bs, nbx), np.int64)
    diff = np.zeros(w + 4, np.uint8)
    for by in range(flags.shape[0]):
        y0 = by * bs + 2
        top = grid[y0]
        diff[:] = 0
        for y in range(y0 + 1, min(y0 + bs, h + 2)):
            row = grid[y]
            for x in range(2, w + 2):
                diff[x] |= row[x] ^ top[x]
        for bx in range(nbx):
            x0 = bx * bs + 2
            v = top[x0]
            f = int(lut[v])
            for x in range(x0, min(x0 + bs, w + 2)):
                if diff[x] or top[x] != v:
                    f = k
                    break
            flags[by, bx] = f
    return flags


@_inl
def _flag_ctx(flags: Any, by: Any, bx: Any, nbx: Any) -> Any:
    """Block ``(by, bx)``'s candidate (its W flag) and context base (W, NW, N, NE flags)."""
    w_ = flags[by, bx - 1] if bx > 0 else 0
    nw = flags[by - 1, bx - 1] if by > 0 and bx > 0 else 0
    n = flags[by - 1, bx] if by > 0 else 0
    ne = flags[by - 1, bx + 1] if by > 0 and bx + 1 < nbx else 0
    return w_, (w_ | (nw << 3) | (n << 6) | (ne << 9)) * _STRIDE


@_inl
def _enc_flags(fprobs: Any, flags: Any, by: int, k: int, low: Any, rng: Any, cache: Any,
               csize: Any, out: Any, pos: Any) -> Any:
    """Code the flags of block row ``by``."""
    nbx = flags.shape[1]
    for bx in range(nbx):
        w_, base = _flag_ctx(flags, by, bx, nbx)
        low, rng, cache, csize, pos = _enc_sym(fprobs, base, flags[by, bx], w_, k + 1, low, rng,
                                               cache, csize, out, pos)
    return low, rng, cache, csize, pos


@_jit
def cm_encode(grid: Any, lut: Any, bad: Any, k: int, bs: int) -> Any:
    """Encode the inner ``h×w`` cells of ``grid``.

    Args:
        grid: ``(h + 2, w + 4)`` uint8 cell bytes, padded by 2 rows on top and 2
            columns each side with the byte of symbol 0.
        lut: byte → symbol (``< k``) table of 256 entries.
        bad: 256 flags, nonzero for bytes outside the alphabet.
        k: Alphabet size, 2..4.
        bs: Block side in cells.

    Returns:
        ``(buffer, n)``: the code is ``buffer[:n]``; ``n > len(buffer)`` means
        the code did not fit and ``n == -1`` that a cell is outside the
        alphabet (the caller must use another coding).
    """
    h = grid.shape[0] - 2
    w = grid.shape[1] - 4
    flags = _block_flags(grid, lut, k, bs)
    acc = 0
    for by in range(flags.shape[0]):
        for bx in range(flags.shape[1]):
            if flags[by, bx] != k:
                acc |= bad[grid[by * bs + 2, bx * bs + 2]]
    probs = np.full(_NCTX * _STRIDE, _PONE // 2, np.uint16)
    fprobs = np.full(_NCTX * _STRIDE, _PONE // 2, np.uint16)
    out = np.empty(h * w // 4 + 1024, np.uint8)
    low = 0
    rng = 0xFFFFFFFF
    cache = 0
    csize = 1
    pos = 0
    for y in range(h):
        by = y // bs
        if y % bs == 0:
            if pos > out.shape[0]:
                return out, pos
            low, rng, cache, csize, pos = _enc_flags(fprobs, flags, by, k, low, rng, cache,
                                                     csize, out, pos)
        for bx in range(flags.shape[1]):
            if flags[by, bx] != k:
                continue
            for x in range(bx * bs, min(bx * bs + bs, w)):
                c = _cell_ctx_lut(grid, lut, y, x)
                v = grid[y + 2, x + 2]
                acc |= bad[v]
                sx = np.int64(lut[v])
                cand = c & 3
                bit = 0 if sx == cand else 1
                low, rng, cache, csize, pos = _enc_bit(probs, c * _STRIDE, bit, low, rng,
                                                       cache, csize, out, pos)
                if bit:
                    low, rng, cache, csize, pos = _enc_rank(probs, c * _STRIDE, sx, cand, k,
                                                            low, rng, cache, csize, out, pos)
    if acc:
        return out, -1
    return out, _flush(low, cache, csize, out, pos)


@_inl
def _dec_flags(fprobs: Any, flags: Any, by: int, k: int, code: Any, rng: Any, inp: Any,
               pos: Any) -> Any:
    """Inverse of :func:`_enc_flags`."""
    nbx = flags.shape[1]
    for bx in range(nbx):
        w_, base = _flag_ctx(flags, by, bx, nbx)
        flags[by, bx], code, rng, pos = _dec_sym(fprobs, base, w_, k + 1, code, rng, inp, pos)
    return code, rng, pos


@_jit
def cm_decode(inp: Any, alphabet: Any, h: int, w: int, k: int, bs: int) -> Any:
    """Decode ``h×w`` cells coded by :func:`cm_encode`.

    Args:
        inp: The code (uint8 array).
        alphabet: symbol → byte table (``k`` entries).
        h: Rows.
        w: Columns.
        k: Alphabet size, 2..4.
        bs: Block side in cells.

    Returns:
        ``(grid, consumed)``: the padded ``(h + 2, w + 4)`` byte grid and how
        many input bytes the decoder read (more than ``len(inp)`` means the
        input was truncated).
    """
    sym = np.empty((h + 2, w + 4), np.uint8)
    sym[:2] = 0
    grid = np.empty((h + 2, w + 4), np.uint8)
    grid[:2] = alphabet[0]
    tsym = np.zeros(w + 4, np.uint8)
    tgrid = np.full(w + 4, alphabet[0], np.uint8)
    probs = np.full(_NCTX * _STRIDE, _PONE // 2, np.uint16)
    fprobs = np.full(_NCTX * _STRIDE, _PONE // 2, np.uint16)
    nbx = (w + bs - 1) // bs
    flags = np.zeros(((h + bs - 1) // bs, nbx), np.int64)
    rng = 0xFFFFFFFF
    code = 0
    pos = 0
    for _ in range(5):
        b = int(inp[pos]) if pos < inp.shape[0] else 0
        code = ((code << 8) | b) & 0xFFFFFFFF
        pos += 1
    for y in range(h):
        by = y // bs
        if y % bs == 0:
            if pos > inp.shape[0] + 8:
                break
            code, rng, pos = _dec_flags(fprobs, flags, by, k, code, rng, inp, pos)
            for bx in range(nbx):
                f = flags[by, bx]
                if f != k:
                    v = alphabet[f]
                    for x in range(bx * bs + 2, min(bx * bs + bs, w) + 2):
                        tsym[x] = f
                        tgrid[x] = v
        sym[y + 2, :] = tsym
        grid[y + 2, :] = tgrid
        for bx in range(nbx):
            if flags[by, bx] != k:
                continue
            for x in range(bx * bs, min(bx * bs + bs, w)):
                c = _cell_ctx(sym, y, x)
                sx = c & 3
                bit, code, rng, pos = _dec_bit(probs, c * _STRIDE, code, rng, inp, pos)
                if bit:
                    sx, code, rng, pos = _dec_rank(probs, c * _STRIDE, sx, k, code, rng, inp, pos)
                sym[y + 2, x + 2] = sx
                grid[y + 2, x + 2] = alphabet[sx]
    return grid, pos
