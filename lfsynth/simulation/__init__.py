"""The simulation layer: synthetic inputs for the ingest layer, with known truth.

Simulators render a scene (synthesis) and write what a device would (ingest formats): a gantry
capture (:mod:`~lfsynth.simulation.gantry`), Lytro-style and Raytrix-style plenoptic raws
(:mod:`~lfsynth.simulation.lytro`, :mod:`~lfsynth.simulation.raytrix`), laser scans with picks
(:mod:`~lfsynth.simulation.scanner`) and the analytic test pattern
(:mod:`~lfsynth.simulation.testpattern`). It is the only layer that uses both synthesis and
ingest (docs/layers.md).
"""
