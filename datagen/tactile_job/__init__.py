"""The tactile job behind ``make tactile-dataset`` (``python -m datagen.tactile_dataset``), one concern a module.

- :mod:`.settings`: conf/tactile_dataset.yaml checked into :class:`TactileSettings`;
- :mod:`.plan`: seeds, the fragments of the source dataset, where each is pressed;
- :mod:`.frames`: one frame (sensor draw, simulation, files) and one fragment;
- :mod:`.preview`: the contact sheet;
- :mod:`.job`: the run over all fragments, resume check, dataset.json and manifest.

Layout and reader: :mod:`datagen.tactile_io`; format: docs/dataset_format.md.
"""
