"""FMI 2.0 co-simulation: the lumped plant as an FMU (`export`), FMUs as plants (`plant`).

`naming` holds the variable names and units both sides use (docs/fmi.md, "The naming rule").
"""
