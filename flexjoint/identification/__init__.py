"""Identification of the unknown plant parameters from a step test (section 3 of the paper).

The rig test, records, model, RLS, output-error fit, uncertainty and report.
"""
