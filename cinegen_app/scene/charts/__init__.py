"""The live charts: the Plots tab's joint, velocity, error, singularity and engine charts (`plots`) and each robot link's latency and telemetry (`latency_plot`), drawn with viser's uPlot."""
