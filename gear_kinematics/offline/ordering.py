"""One gear's rows in log-time order across chunks and files, in bounded memory.

The analyses pair messages by log time (a ``joint_states`` with the latest
``actuator/length`` at or before it, a ``mechanism/joints`` with the latest of either) and by
header stamp (a ``mechanism/joints`` with the ``joint_states`` of the same update), over the
recording sorted by log time, ties in the order the messages were read. :class:`Ordered`
gives a gear's analysis (a :class:`Paired`) its rows in that order without holding the
recording: rows wait in a window of :data:`WINDOW_NS` of log time, then are released in
sorted blocks, the joints :data:`LAG_NS` behind the lengths and states; the analysis keeps
the recent lengths and states a joints message may still pair with, and the rest goes.

That is the sorted recording's pairing exactly as long as no message arrives more than the
window behind the newest one (the node and rosbag2 log in arrival order), the stamps of
``joint_states`` increase with log time, and each joints message's partner is logged within
the window of it. Anything else is noticed (:attr:`Ordered.violated`), and the recording is
then read again with every row held to the end (``window_ns=None``): one release, sorted
whole, the same pairing with no assumption.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
import copy
from typing import Any

import numpy as np
import numpy.typing as npt

from gear_kinematics.offline.decode import (
    IntArray,
    stamp_ns,
    TOPIC_JOINT_STATES,
    TOPIC_JOINTS,
    TOPIC_LENGTH,
)

#: A message may arrive this far (log time) behind the newest one and still be in order.
WINDOW_NS = 10_000_000_000
#: mechanism/joints are released this much behind the lengths and states: a partner logged
#: after its joints message is there when the joints message is paired.
LAG_NS = 5_000_000_000
#: States are kept this long before the joints' cut: a partner logged before its joints.
KEEP_NS = 5_000_000_000
#: A release waits for at least this much more log time (fewer, larger blocks: the model is
#: solved a block at a time).
STEP_NS = 20_000_000_000
#: Stamps of joints messages whose partner may still come, at most (8 bytes each).
MAX_AWAITED = 1 << 20
_TOPICS = (TOPIC_LENGTH, TOPIC_JOINT_STATES, TOPIC_JOINTS)
_ARRIVAL = '_arrival'  # the column of pending rows that keeps the order they came in


class Rows:
    """Rows of one topic: log times (ns) and columns of one row per message.

    Never changed in place once made (copies of a reading's state share them).
    """

    __slots__ = ('log_time_ns', 'columns')

    def __init__(self, log_time_ns: IntArray, columns: Mapping[str, npt.NDArray[Any]]) -> None:
        self.log_time_ns = log_time_ns
        self.columns = dict(columns)

    def __len__(self) -> int:
        return int(self.log_time_ns.size)

    def __getitem__(self, name: str) -> npt.NDArray[Any]:
        return self.columns[name]

    def __deepcopy__(self, memo: dict[int, Any]) -> Rows:
        return self

    def take(self, index: Any) -> Rows:
        """The rows at ``index`` (an index array, a mask or a slice)."""
        return Rows(self.log_time_ns[index], {k: v[index] for k, v in self.columns.items()})

    def with_columns(self, **more: npt.NDArray[Any]) -> Rows:
        """These rows with more columns."""
        return Rows(self.log_time_ns, {**self.columns, **more})

    @property
    def stamp_ns(self) -> IntArray:
        """Header stamps in ns (topics with a header)."""
        return stamp_ns(self.columns['sec'], self.columns['nanosec'])

    @staticmethod
    def concat(parts: Sequence[Rows]) -> Rows:
        """The rows of ``parts``, one after the other."""
        if len(parts) == 1:
            return parts[0]
        return Rows(np.concatenate([p.log_time_ns for p in parts]),
                    {k: np.concatenate([p.columns[k] for p in parts]) for k in parts[0].columns})


def latest_at_or_before(table: Rows | None, log_time_ns: IntArray) -> IntArray:
    """Index of the last row of sorted ``table`` logged at or before each time (-1: none)."""
    if table is None:
        return np.full(log_time_ns.size, -1, dtype=np.int64)
    return np.asarray(np.searchsorted(table.log_time_ns, log_time_ns, side='right') - 1,
                      dtype=np.int64)


class Paired:
    """A gear's analysis, fed its rows in log-time order by :class:`Ordered`.

    A subclass turns each released block into what it keeps: :meth:`lengths` and
    :meth:`states` return the rows to remember (with columns of their own) for the pairing,
    :meth:`joints` gets, for each joints row, the index in :attr:`recent_lengths` and
    :attr:`recent_states` of the latest length and state at or before it and of its partner
    state (same stamp), -1 where there is none. ``whole`` is set when every row comes in one
    final release (nothing is then forgotten, and the partners are exact whatever the stamps).
    """

    #: Duplicate joint_states stamps end a windowed reading (the partner is then "the last
    #: state with that stamp", which may come at any time).
    strict_stamps = False
    #: Attributes shared, not copied, when the reading's state is copied (a geometry).
    _shared: tuple[str, ...] = ()

    def __init__(self) -> None:
        self.whole = False
        self.recent_lengths: Rows | None = None
        self.recent_states: Rows | None = None   # with a 'stamp_ns' column
        self.has_lengths = self.has_states = self.has_joints = False
        self.unique_stamps: bool | None = None   # None: no two joint_states stamps alike yet
        self.violated = False
        self._stamp_max: int | None = None
        self._evicted_max: int | None = None
        self._awaited: list[IntArray] = []  # stamps of joints whose partner may still come
        self._awaited_count = 0
        self._awaited_full = False

    def __deepcopy__(self, memo: dict[int, Any]) -> Paired:
        for name in self._shared:
            memo[id(getattr(self, name))] = getattr(self, name)
        new = type(self).__new__(type(self))
        new.__dict__.update(copy.deepcopy(self.__dict__, memo))
        return new

    # --- what a subclass does with each block ------------------------------------------

    def lengths(self, rows: Rows) -> Rows:
        """Take a block of ``actuator/length`` rows; return the rows to remember."""
        return rows

    def states(self, rows: Rows, length: IntArray) -> Rows:
        """Take a block of ``joint_states`` rows, each with its latest length; remember."""
        return rows

    def joints(self, rows: Rows, length: IntArray, state: IntArray, partner: IntArray
               ) -> None:
        """Take a block of ``mechanism/joints`` rows with their pairings."""

    # --- the pairing ---------------------------------------------------------------------

    def release(self, lengths: Rows | None, states: Rows | None, joints: Rows | None,
                joints_cut_ns: int | None, final: bool) -> None:
        """One sorted block of each topic (:class:`Ordered`): lengths, states, then joints."""
        if lengths is not None:
            self.has_lengths = True
            kept = self.lengths(lengths)
            self.recent_lengths = (kept if self.recent_lengths is None else
                                   Rows.concat([self.recent_lengths, kept]))
        if states is not None:
            self.has_states = True
            stamps = states.stamp_ns
            self._check_stamps(stamps)
            kept = self.states(states, latest_at_or_before(self.recent_lengths,
                                                           states.log_time_ns))
            kept = kept.with_columns(stamp_ns=stamps)
            self.recent_states = (kept if self.recent_states is None else
                                  Rows.concat([self.recent_states, kept]))
        if joints is not None:
            self.has_joints = True
            t = joints.log_time_ns
            self.joints(joints, latest_at_or_before(self.recent_lengths, t),
                        latest_at_or_before(self.recent_states, t),
                        self._partners(joints.stamp_ns, final))
        if not final and joints_cut_ns is not None:
            self._forget(joints_cut_ns)

    def _check_stamps(self, stamps: IntArray) -> None:
        """Keep the state stamps increasing (so unique), or learn they are not unique."""
        if self.whole or self.unique_stamps is False:
            return
        previous = self._stamp_max
        if not (np.all(np.diff(stamps) > 0) and (previous is None or stamps[0] > previous)):
            pool = stamps if self.recent_states is None else np.concatenate(
                [self.recent_states['stamp_ns'], stamps])
            if np.unique(pool).size < pool.size:
                self.unique_stamps = False
                self.violated = self.violated or self.strict_stamps
            else:  # back in time without a duplicate in sight: cannot tell
                self.violated = True
            return
        self._stamp_max = int(stamps[-1])
        if self._awaited_full:
            self.violated = True  # some joints message taken to have no partner may have one
        elif self._awaited:
            awaited = np.concatenate(self._awaited)
            if np.any(np.isin(stamps, awaited)):
                self.violated = True  # a joints message was taken to have no partner
            left = awaited[awaited > self._stamp_max]
            self._awaited, self._awaited_count = ([left] if left.size else []), int(left.size)

    def _partners(self, stamps: IntArray, final: bool) -> IntArray:
        """Index in :attr:`recent_states` of the state with each stamp (-1: none)."""
        none = np.full(stamps.size, -1, dtype=np.int64)
        if self.unique_stamps is False:
            return none
        table = self.recent_states
        if self.whole:
            if table is None:
                return none
            order = np.argsort(table['stamp_ns'], kind='stable')
            known = table['stamp_ns'][order]
            at = np.searchsorted(known, stamps, side='right') - 1
            at_ok = np.maximum(at, 0)
            return np.where((at >= 0) & (known[at_ok] == stamps), order[at_ok], -1)
        if table is None:
            found = np.zeros(stamps.size, dtype=bool)
            at_ok = np.zeros(stamps.size, dtype=np.intp)
        else:
            known = table['stamp_ns']  # increasing, as _check_stamps keeps them
            at = np.searchsorted(known, stamps)
            at_ok = np.minimum(at, known.size - 1)
            found = (at < known.size) & (known[at_ok] == stamps)
        missing = stamps[~found]
        if self._evicted_max is not None and np.any(missing <= self._evicted_max):
            self.violated = True  # its partner may have been forgotten
        if not final and not self._awaited_full:
            later = missing if self._stamp_max is None else missing[missing > self._stamp_max]
            if later.size:
                self._awaited.append(later)
                self._awaited_count += int(later.size)
                if self._awaited_count > MAX_AWAITED:  # a state from now on ends the window
                    self._awaited, self._awaited_count, self._awaited_full = [], 0, True
        return np.where(found, at_ok, -1).astype(np.int64)

    def _forget(self, joints_cut_ns: int) -> None:
        """Drop what no later joints row can pair with (each table keeps its last row before)."""
        if self.recent_lengths is not None:
            i = int(np.searchsorted(self.recent_lengths.log_time_ns, joints_cut_ns))
            if i > 1:
                self.recent_lengths = self.recent_lengths.take(slice(i - 1, None))
        if self.recent_states is not None:
            i = int(np.searchsorted(self.recent_states.log_time_ns, joints_cut_ns - KEEP_NS))
            if i > 1:
                gone = self.recent_states['stamp_ns'][:i - 1]
                top = int(np.max(gone))
                self._evicted_max = top if self._evicted_max is None else max(
                    self._evicted_max, top)
                self.recent_states = self.recent_states.take(slice(i - 1, None))


class Ordered:
    """One gear's rows, held in a window of log time and released sorted to a :class:`Paired`.

    ``window_ns`` None holds every row to :meth:`finish` (one release: no assumption made).
    """

    def __init__(self, sink: Paired, window_ns: int | None = WINDOW_NS) -> None:
        self.sink = sink
        sink.whole = window_ns is None
        self.window_ns = window_ns
        self._pending: dict[str, list[Rows]] = {t: [] for t in _TOPICS}
        self._arrived = dict.fromkeys(_TOPICS, 0)
        self._high_ns: int | None = None
        self._cut_ns: int | None = None
        self._joints_cut_ns: int | None = None
        self._late = False

    @property
    def violated(self) -> bool:
        """Whether the order could not be kept in the window (read again whole)."""
        return self._late or self.sink.violated

    def add(self, topic: str, log_time_ns: IntArray, values: Mapping[str, npt.NDArray[Any]]
            ) -> None:
        """Rows of one topic as decoded (any order)."""
        n = int(log_time_ns.size)
        if not n:
            return
        start = self._arrived[topic]
        self._arrived[topic] = start + n
        if self._cut_ns is not None and self._joints_cut_ns is not None:
            cut = self._joints_cut_ns if topic == TOPIC_JOINTS else self._cut_ns
            if int(log_time_ns.min()) < cut:
                self._late = True
        self._pending[topic].append(Rows(log_time_ns, {
            **values, _ARRIVAL: np.arange(start, start + n, dtype=np.int64)}))
        high = int(log_time_ns.max())
        self._high_ns = high if self._high_ns is None else max(self._high_ns, high)

    def advance(self) -> None:
        """Release what the window has passed (between batches: a batch is added whole)."""
        if self.window_ns is None or self._high_ns is None:
            return
        cut = self._high_ns - self.window_ns
        if self._cut_ns is None or cut - self._cut_ns >= STEP_NS:
            self._release(cut, cut - LAG_NS, final=False)

    def finish(self) -> None:
        """Release every row left."""
        self._release(None, None, final=True)

    def _release(self, cut_ns: int | None, joints_cut_ns: int | None, final: bool) -> None:
        blocks = {t: self._take(t, joints_cut_ns if t == TOPIC_JOINTS else cut_ns)
                  for t in _TOPICS}
        if not final:
            self._cut_ns, self._joints_cut_ns = cut_ns, joints_cut_ns
        self.sink.release(blocks[TOPIC_LENGTH], blocks[TOPIC_JOINT_STATES],
                          blocks[TOPIC_JOINTS], joints_cut_ns, final)

    def _take(self, topic: str, cut_ns: int | None) -> Rows | None:
        """The pending rows logged before ``cut_ns`` (all for None), sorted; the rest stay."""
        taken: list[Rows] = []
        kept: list[Rows] = []
        for rows in self._pending[topic]:
            if cut_ns is None or int(rows.log_time_ns.max()) < cut_ns:
                taken.append(rows)
            elif int(rows.log_time_ns.min()) < cut_ns:
                early = rows.log_time_ns < cut_ns
                taken.append(rows.take(early))
                kept.append(rows.take(~early))
            else:
                kept.append(rows)
        self._pending[topic] = kept
        if not taken:
            return None
        rows = Rows.concat(taken)
        order = np.lexsort((rows[_ARRIVAL], rows.log_time_ns))
        return Rows(rows.log_time_ns[order],
                    {k: v[order] for k, v in rows.columns.items() if k != _ARRIVAL})
