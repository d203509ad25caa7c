"""Identification of the unknown plant parameters from a step test (section 3 of the paper): the rig test, records, model, RLS, output-error fit and report."""
