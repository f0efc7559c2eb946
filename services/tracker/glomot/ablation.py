"""The paper's ablation variants (its Tables 2 and 3), each a model trained on its own.

Table 2 switches three parts on and off: NM, the node motion status update (buffered and
last-keyframe nodes advanced by their velocity, in the pruning and in the motion features);
SMP, SMPNet's message passing (ACAM, the node stream, the message-passing rounds, TAM) against a
plain edge classifier (MLPs on each edge's features alone); PD, the pseudo-depth features (off:
D = 0, so f_pd is zero). Table 3 keeps NM and SMP and feeds one pseudo-depth part alone (D_size,
D_pos or D_occ with weight 1) against none and the fused D = 0.4 D_size + 0.2 D_pos + 0.4 D_occ.

A variant changes both what the network sees (the training graphs are built with its settings)
and the network itself, so each is retrained (`fleetsight train glomot --variant NAME`) and
evaluated with its own settings (`fleetsight eval tracking --tracker glomot --ablation DIR`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from fleetsight.common.errors import ConfigError

from .network import Architecture
from .settings import GlomotSettings

FUSED = (0.4, 0.2, 0.4)
NO_DEPTH = (0.0, 0.0, 0.0)
ABLATION_WEIGHTS = Path(__file__).with_name("weights") / "ablation"


@dataclass(frozen=True)
class Variant:
    name: str
    motion_update: bool  # NM
    message_passing: bool  # SMP
    pseudo_depth: tuple[float, float, float]  # PD weights (size, position, occlusion)
    table: str  # which of the paper's tables the row belongs to ("2", "3" or "2,3")

    @property
    def uses_depth(self) -> bool:
        return any(w > 0 for w in self.pseudo_depth)

    def settings(self, base: GlomotSettings | None = None) -> GlomotSettings:
        """base (the defaults for None) with this variant's NM and PD."""
        return (base or GlomotSettings()).model_copy(
            update={"motion_update": self.motion_update, "pseudo_depth": self.pseudo_depth}
        )

    def architecture(self) -> Architecture:
        return Architecture(message_passing=self.message_passing)

    def weights_in(self, folder: Path) -> Path:
        return folder / f"glomot_{self.name}.npz"

    def describe(self) -> dict[str, object]:
        return {
            "variant": self.name,
            "NM": self.motion_update,
            "SMP": self.message_passing,
            "PD": list(self.pseudo_depth),
            "table": self.table,
        }


# Training order: the reference first, then one part off at a time, the pseudo-depth parts, and
# the remaining combinations of Table 2.
VARIANTS: tuple[Variant, ...] = (
    Variant("full", True, True, FUSED, "2,3"),
    Variant("no-nm", False, True, FUSED, "2"),
    Variant("no-smp", True, False, FUSED, "2"),
    Variant("no-pd", True, True, NO_DEPTH, "2,3"),
    Variant("pd-size", True, True, (1.0, 0.0, 0.0), "3"),
    Variant("pd-pos", True, True, (0.0, 1.0, 0.0), "3"),
    Variant("pd-occ", True, True, (0.0, 0.0, 1.0), "3"),
    Variant("nm-only", True, False, NO_DEPTH, "2"),
    Variant("smp-only", False, True, NO_DEPTH, "2"),
    Variant("pd-only", False, False, FUSED, "2"),
    Variant("none", False, False, NO_DEPTH, "2"),
)
VARIANT_NAMES = tuple(v.name for v in VARIANTS)


def variant(name: str) -> Variant:
    for candidate in VARIANTS:
        if candidate.name == name:
            return candidate
    raise ConfigError(f"unknown GLoMOT variant {name!r}: one of {', '.join(VARIANT_NAMES)}")


def variants_in(folder: Path) -> list[Variant]:
    """The variants whose weight file is in folder (in VARIANTS' order); ConfigError if none."""
    if not folder.is_dir():
        raise ConfigError(f"--ablation {folder}: not a folder of GLoMOT variant weights")
    found = [v for v in VARIANTS if v.weights_in(folder).is_file()]
    if not found:
        names = ", ".join(v.weights_in(folder).name for v in VARIANTS[:2])
        raise ConfigError(f"--ablation {folder}: no variant weights ({names}, ...) in it")
    return found
