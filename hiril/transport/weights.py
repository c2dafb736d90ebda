"""Versioned weights between the learner and the gates (ARCHITECTURE §6).

The learner publishes a small ``WeightsMeta`` (version, sha256, size) on ``weights/meta``
and answers gets on ``weights/blob`` with the blob: ``torch.save`` of
``BaseAgent.policy_state()`` (actor, and critic when the agent scores risk, plus
env_steps). A gate fetches the blob on a version change *on its own thread*
(:class:`WeightFetcher`), checks the hash and loads it between two steps
(:class:`WeightFollower`, shared by the gate and by local-inference workers).
"""

from __future__ import annotations

import hashlib
import io
import logging
import queue
import threading
from typing import Any

import torch

from hiril.transport.codec import Decoder, Rejected
from hiril.transport.messages import WeightsMeta
from hiril.transport.session import Node

log = logging.getLogger(__name__)


def encode_policy(state: dict[str, Any]) -> bytes:
    """Blob bytes of a policy state (tensors + plain values; loadable with weights_only=True).
    ``BaseAgent.policy_state`` gives CPU tensors whatever the learner's --device, so the blob is
    the same a CPU learner would send."""
    buf = io.BytesIO()
    torch.save(state, buf)
    return buf.getvalue()


def decode_policy(blob: bytes) -> dict[str, Any]:
    """The policy state of a blob, its tensors on the CPU (where gates and local workers act)."""
    return torch.load(io.BytesIO(blob), weights_only=True, map_location="cpu")


def sha256(blob: bytes) -> str:
    return hashlib.sha256(blob).hexdigest()


class WeightFetcher:
    """Gets ``weights/blob`` for requested metas on a background thread.

    :meth:`request` never blocks; :meth:`results` returns (meta, policy state) pairs whose
    blob matched the meta's hash (a blob of another version is dropped: the next meta
    triggers a new get)."""

    def __init__(self, node: Node, timeout_s: float = 5.0) -> None:
        self.node, self.timeout_s = node, timeout_s
        self._todo: queue.Queue[WeightsMeta | None] = queue.Queue()
        self._done: queue.Queue[tuple[WeightsMeta, dict[str, Any]]] = queue.Queue()
        self.failures = 0
        self._thread = threading.Thread(target=self._run, daemon=True, name="weights-fetch")
        self._thread.start()

    def request(self, meta: WeightsMeta) -> None:
        self._todo.put(meta)

    def results(self) -> list[tuple[WeightsMeta, dict[str, Any]]]:
        out = []
        while True:
            try:
                out.append(self._done.get_nowait())
            except queue.Empty:
                return out

    def close(self) -> None:
        self._todo.put(None)
        self._thread.join(self.timeout_s + 1.0)

    def _run(self) -> None:
        while (meta := self._todo.get()) is not None:
            while True:  # only the newest request matters
                try:
                    newer = self._todo.get_nowait()
                except queue.Empty:
                    break
                if newer is None:
                    return
                meta = newer
            try:
                blobs = self.node.get(self.node.keys.weights_blob, timeout_s=self.timeout_s)
            except Exception as exc:  # noqa: BLE001 - the session may be closing
                log.warning("weights get failed: %s", exc)
                self.failures += 1
                continue
            match = [b for b in blobs if sha256(b) == meta.sha256]
            if not match:
                self.failures += 1
                log.info("weights v%d: no blob with its hash (learner moved on?)", meta.version)
                continue
            self._done.put((meta, decode_policy(match[0])))


class WeightFollower:
    """Keeps an agent at the newest policy the learner announces: the gate's and a local worker's.

    Every ``weights/meta`` newer than the version held and the one already asked for is requested
    once (:class:`WeightFetcher`, off this thread); :meth:`poll`, called between two steps, loads
    each blob that arrived newer than the held version. The agent keeps the larger of its own and
    the blob's env-step count, so its exploration schedule never runs backwards."""

    def __init__(self, node: Node, decoder: Decoder, capacity: int = 64) -> None:
        self.meta_q = node.subscribe(node.keys.weights_meta, capacity=capacity)
        self.decoder = decoder
        self.fetcher = WeightFetcher(node)
        self.version = 0
        """The version the agent holds (0: its own initial weights)."""
        self._asked = 0

    def poll(self, agent: Any) -> int:
        """Ask for newer versions and load what arrived into ``agent`` (None: not built yet, nothing
        is loaded); returns how many versions were loaded."""
        for item in self.meta_q.drain():
            meta = self.decoder.decode(item.payload, key=item.key)
            if not isinstance(meta, Rejected) and meta.version > max(self.version, self._asked):
                self._asked = meta.version
                self.fetcher.request(meta)
        loaded = 0
        for meta, state in self.fetcher.results():
            if agent is None or meta.version <= self.version:
                continue
            local_steps = agent.env_steps
            agent.load_policy_state(state)
            agent.env_steps = max(local_steps, agent.env_steps)
            self.version = meta.version
            loaded += 1
            log.info("loaded weights version %d (learner step %d)", meta.version, meta.learner_step)
        return loaded

    def close(self) -> None:
        self.fetcher.close()
