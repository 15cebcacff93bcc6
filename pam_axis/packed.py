"""Packed float64 layouts: named entries of fixed length, one after the other in one vector.

The compiled kernels read their parameters, settings and statistics from flat float64 vectors. Each such
vector is declared once as a :class:`Layout` - its entries' names and lengths, in order - and everything
else follows from that declaration: each entry's offset, the vector's size, packing a mapping of values into
a vector and unpacking a vector into a mapping.

The kernels index the vectors through module-level integer constants taken from the layout's offsets::

    THETA = Layout([("carriage_mass", 1), ("force_a", 4), ...])
    MC = THETA.offset["carriage_mass"]  # an int: numba freezes it into the compiled code
    FA = THETA.offset["force_a"]

numba treats module-level ints as compile-time constants, so a kernel that reads ``th[MC]`` indexes with a
literal, as it would with a hand-written ``MC = 0``; it never looks an offset up while it runs.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["Layout"]


class Layout:
    """The layout of one packed float64 vector: named entries of fixed length, in order.

    Parameters
    ----------
    entries : iterable of (str, int)
        Each entry's name and length (a positive int), in the order they are packed.

    Raises
    ------
    ValueError
        When there are no entries, a name is empty or given twice, or a length is not a positive int.

    Attributes
    ----------
    entries : tuple of (str, int)
        The entries as declared.
    names : tuple of str
        The entries' names, in order.
    length : Mapping[str, int]
        Each entry's length (read-only).
    offset : Mapping[str, int]
        Each entry's first index in the vector (read-only).
    size : int
        Length of a packed vector: the sum of the entries' lengths.
    """

    __slots__ = ("entries", "length", "names", "offset", "size")

    entries: tuple[tuple[str, int], ...]
    names: tuple[str, ...]
    length: Mapping[str, int]
    offset: Mapping[str, int]
    size: int

    def __init__(self, entries: Iterable[tuple[str, int]]) -> None:
        declared = tuple((name, size) for name, size in entries)
        if not declared:
            raise ValueError("a layout needs at least one entry")
        offset: dict[str, int] = {}
        length: dict[str, int] = {}
        pos = 0
        for name, size in declared:
            if not isinstance(name, str) or not name:
                raise ValueError(f"layout entry name {name!r} must be a non-empty str")
            if name in offset:
                raise ValueError(f"layout entry {name!r} is declared twice")
            if isinstance(size, bool) or not isinstance(size, int | np.integer) or size < 1:
                raise ValueError(f"layout entry {name!r}: length {size!r} must be a positive int")
            offset[name] = pos
            length[name] = int(size)
            pos += int(size)
        object.__setattr__(self, "entries", tuple((name, length[name]) for name, _ in declared))
        object.__setattr__(self, "names", tuple(offset))
        object.__setattr__(self, "length", MappingProxyType(length))
        object.__setattr__(self, "offset", MappingProxyType(offset))
        object.__setattr__(self, "size", pos)

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError("a Layout is immutable")

    def __iter__(self) -> Iterator[tuple[str, int]]:
        """Iterate over the entries, (name, length) in order."""
        return iter(self.entries)

    def __contains__(self, name: object) -> bool:
        """Whether the layout has an entry of that name."""
        return name in self.offset

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Layout):
            return NotImplemented
        return self.entries == other.entries

    def __hash__(self) -> int:
        return hash(self.entries)

    def __repr__(self) -> str:
        return f"Layout({list(self.entries)!r})"

    def slice(self, name: str) -> slice:
        """Return the index range of one entry in a packed vector.

        Parameters
        ----------
        name : str
            An entry of the layout.

        Returns
        -------
        slice
            ``offset[name] : offset[name] + length[name]``.
        """
        start = self.offset[name]
        return slice(start, start + self.length[name])

    def zeros(self) -> np.ndarray:
        """Return a packed vector of zeros, float64 of ``size``."""
        return np.zeros(self.size)

    def pack(self, values: Mapping[str, ArrayLike]) -> np.ndarray:
        """Pack one value per entry into a new float64 vector.

        Parameters
        ----------
        values : Mapping[str, array_like]
            Every entry's value by name: a scalar or a one-element sequence for an entry of length 1, a
            sequence of the entry's length otherwise.

        Returns
        -------
        numpy.ndarray
            The packed vector, float64 of ``size``.

        Raises
        ------
        ValueError
            When an entry is missing, a name is not in the layout, or a value does not have its entry's
            length.
        """
        missing = [name for name in self.names if name not in values]
        unknown = [name for name in values if name not in self.offset]
        if missing or unknown:
            raise ValueError(f"pack: missing entries {missing}, unknown entries {unknown}")
        out = np.empty(self.size)
        for name, size in self.entries:
            value = np.asarray(values[name], dtype=np.float64)
            if value.size != size or value.ndim > 1:
                raise ValueError(f"pack: entry {name!r} takes {size} value(s), got shape {value.shape}")
            start = self.offset[name]
            out[start : start + size] = value.reshape(size)
        return out

    def unpack(self, vector: ArrayLike) -> dict[str, float | np.ndarray]:
        """Read a packed vector back into one value per entry.

        Parameters
        ----------
        vector : array_like
            A packed vector of ``size`` entries.

        Returns
        -------
        dict[str, float | numpy.ndarray]
            Every entry by name, in layout order: a float for an entry of length 1, a new float64 array of
            the entry's length otherwise.

        Raises
        ------
        ValueError
            When ``vector`` is not one-dimensional of ``size`` entries.
        """
        vec = np.asarray(vector, dtype=np.float64)
        if vec.shape != (self.size,):
            raise ValueError(f"unpack: a vector of this layout has shape ({self.size},), got {vec.shape}")
        out: dict[str, float | np.ndarray] = {}
        for name, size in self.entries:
            start = self.offset[name]
            out[name] = float(vec[start]) if size == 1 else vec[start : start + size].copy()
        return out
