"""Using the FMUs elsewhere: SSP export for libcosim and other SSP tools, FMI cross-check files, the FMUs' documentation pages."""
