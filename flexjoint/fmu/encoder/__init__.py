"""The encoder FMU ``EncoderSpeed``: a joint's speed as an incremental encoder rig measures it.

The model is :mod:`flexjoint.fmu.encoder.core` (counts, count differences over the sample
period, a moving average); ``flexjoint experiment`` and the identification use the same
functions.  Standard library and numpy only: the FMU bundles this package under another
name, so its modules import each other relatively.
"""
