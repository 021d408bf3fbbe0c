"""The `vision` artifact (written by `decoup train-vision`): reading its ensembles back, and the estimator the loop
uses. Its files: <ensemble>.pt (members, widths, fields, crop, weights), metrics.json, loss_curves.png; its
manifest records the state layout it predicts, the ensembles' names and the opening direction it learnt."""

from __future__ import annotations

from decoup.artifacts import VISION, ArtifactStore
from decoup.sim.state import LAYOUT
from decoup.vision.pointnet import Ensemble

KIND = VISION
SCHEMA_VERSION = 3  # 2: clouds anchored, positions predicted relative to the anchor; 3: ensembles name their
# fields and crop, and an optional handle ensemble


def load(store: ArtifactStore, ref: str = "latest", layout: str = LAYOUT.version) -> dict[str, Ensemble]:
    """The ensembles of a vision artifact by name; refused when it predicts another state layout."""
    return _load(resolve(store, ref, layout))


def estimator(store: ArtifactStore, ref: str = "latest", open_margin: float = 0.0):
    """A StateEstimator for a vision artifact (its ensembles, and the opening direction it recorded)."""
    from decoup.vision.estimator import StateEstimator

    art = resolve(store, ref, LAYOUT.version)
    return StateEstimator(_load(art), open_axis=art.manifest.get("open_axis"), open_margin=open_margin)


def resolve(store: ArtifactStore, ref: str, layout: str = LAYOUT.version):
    return store.resolve(KIND, ref, schema_version=SCHEMA_VERSION, expect={"state_layout": layout})


def _load(art) -> dict[str, Ensemble]:
    out = {}
    for name in art.manifest["ensembles"]:
        blob = art.torch_load(f"{name}.pt")
        ens = Ensemble(blob["members"], blob["out_dim"], tuple(blob["width"]), positions=tuple(blob["positions"]),
                       fields=tuple(blob["fields"]), crop=blob["crop"], points=blob["points"])
        ens.load_state_dict(blob["state_dict"])
        out[name] = ens
    return out
