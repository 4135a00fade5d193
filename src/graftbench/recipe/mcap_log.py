"""One MCAP file per run: the loss curve and every validation window's prediction.

JSON-schema channels, readable by the `mcap` reader and Foxglove:
  /train/loss          {step, loss}
  /eval/prediction     {window, episode_index, frame_index, pred [T][D], gt [T][D], is_pad [T]}
"""

from __future__ import annotations

import json
from pathlib import Path

from ..data import keys

LOSS_SCHEMA = {"type": "object", "properties": {"step": {"type": "integer"}, "loss": {"type": "number"}}}
NUM_2D = {"type": "array", "items": {"type": "array", "items": {"type": "number"}}}
PRED_SCHEMA = {
    "type": "object",
    "properties": {
        "window": {"type": "integer"},
        keys.EPISODE_INDEX: {"type": "integer"},
        keys.FRAME_INDEX: {"type": "integer"},
        "pred": NUM_2D,
        "gt": NUM_2D,
        "is_pad": {"type": "array", "items": {"type": "boolean"}},
    },
}
T0_NS = 1_700_000_000_000_000_000  # log times are synthetic and ordered: step / window number


def write(path: Path, losses: list[float], predictions: list[dict], fps: int) -> None:
    from mcap.writer import CompressionType, Writer

    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="", library="graftbench")
        s_loss = w.register_schema("graftbench.TrainLoss", "jsonschema", json.dumps(LOSS_SCHEMA).encode())
        s_pred = w.register_schema("graftbench.ActionChunkPrediction", "jsonschema", json.dumps(PRED_SCHEMA).encode())
        c_loss = w.register_channel("/train/loss", "json", s_loss)
        c_pred = w.register_channel("/eval/prediction", "json", s_pred)
        for step, loss in enumerate(losses):
            t = T0_NS + step * 1_000_000
            w.add_message(
                c_loss,
                log_time=t,
                publish_time=t,
                sequence=step,
                data=json.dumps({"step": step + 1, "loss": loss}).encode(),
            )
        for p in predictions:
            t = T0_NS + int(p[keys.FRAME_INDEX] * 1e9 / fps)
            w.add_message(c_pred, log_time=t, publish_time=t, sequence=p["window"], data=json.dumps(p).encode())
        w.finish()


def read(path: Path, topic: str) -> list[dict]:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=[topic])]
