"""Datasets (our generator's layout and the authors' TransFrag27K layout) and the LightningDataModule."""
