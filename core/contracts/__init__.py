"""One I/O contract per exported model: what the raw input becomes before the network and what its output
means after it.  Training's evaluation, the exporters (which write every parameter into the ONNX
metadata) and the rig (which reads them back from there) all go through these classes, so the two ends
cannot drift apart.

* :class:`SegmenterContract` (``io_contract`` = "segmenter/1")
* :class:`MaterialContract` ("material/1"): its crop margin is part of the contract (issue 14)
* :class:`ContactContract` ("contact/1")

numpy + OpenCV only; bad metadata or input raises a one-line :class:`ContractError` naming the key.
"""
from __future__ import annotations

from core.contracts.base import CONTRACT_KEY, ContractError, decode_metadata, encode_metadata
from core.contracts.contact import ContactContract
from core.contracts.material import MaterialContract
from core.contracts.segmenter import SegmenterContract

__all__ = ["CONTRACT_KEY", "ContactContract", "ContractError", "MaterialContract", "SegmenterContract",
           "decode_metadata", "encode_metadata"]
