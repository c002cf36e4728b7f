"""Running programs on data: the clip context, the batched and streaming interpreters.

The batched interpreter evaluates a program on a whole clip, node by node (what
fitness uses); the streaming one (:class:`Controller`) steps frame by frame with
state (what the simulator and a robot use). Both give the same commands.
"""

from imitgp.evaluate.batched import BatchedResult, run_batched
from imitgp.evaluate.context import clip_context
from imitgp.evaluate.streaming import Controller

__all__ = ["BatchedResult", "Controller", "clip_context", "run_batched"]
