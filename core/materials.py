"""The material classes every layer names: the generator's renders, the COCO writer, the classifier's logits,
the fragment database and the benchmarks all use this one list, in this one order.
"""
from __future__ import annotations

MATERIALS: tuple[str, ...] = ("glass", "acrylic", "colored_crystal", "colorless_crystal", "plastic")
"""The five material classes, in the order used for COCO category ids (1..5) and classifier logits."""
