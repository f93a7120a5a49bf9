"""The simulated world of broken objects: scenes with known ground truth for the benchmarks, the tests and
the simulated rig.

:mod:`simworld.scenes` breaks the data generator's objects, lays the fragments on the table, renders their
silhouettes and presses the GelSight simulator along their edges; :mod:`simworld.face_presses` presses it
against their fracture faces. It is not an algorithm: it sits above both datagen (geometry, tactile
simulator) and reassembly (reconstruction, contours), which must not import it. hardware's sim rig imports
it lazily, inside functions (``tests/test_layers.py`` holds the allowed import directions).
"""
