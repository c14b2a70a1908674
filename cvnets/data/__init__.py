"""Datasets and the one LightningDataModule every task uses."""

from cvnets.data.datamodule import DataModule

__all__ = ["DataModule"]
