"""A training run killed from outside, for resume tests: its own module, so that tests.helpers (which
subprocess scripts import) does not pull in Lightning."""

from __future__ import annotations

import os
import signal

import lightning as L


class SigkillAtEpoch(L.Callback):
    """SIGKILLs its own process when epoch `epoch` starts (the epochs before it, and their checkpoints, are
    complete): a training run killed from outside, for resume tests."""

    def __init__(self, epoch: int) -> None:
        self.epoch = epoch

    def on_train_epoch_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if trainer.current_epoch == self.epoch:
            os.kill(os.getpid(), signal.SIGKILL)
