"""Keep one early checkpoint: BID's forward contrast uses an undertrained policy of the same run."""

from __future__ import annotations

from pathlib import Path

import lightning as L


class WeakCheckpoint(L.Callback):
    def __init__(self, dirpath: str, epoch: int = 2, filename: str = "weak.ckpt") -> None:
        super().__init__()
        if epoch < 1:
            raise ValueError(f"callbacks.weak_checkpoint.epoch must be >= 1, got {epoch}")
        self.path, self.epoch = Path(dirpath) / filename, epoch

    def on_train_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if trainer.current_epoch + 1 == self.epoch and not trainer.sanity_checking:
            trainer.save_checkpoint(self.path)  # Lightning writes through a temporary file
