"""Using the FMUs elsewhere: SSP export, FMI cross-check files, the FMUs' documentation pages."""
