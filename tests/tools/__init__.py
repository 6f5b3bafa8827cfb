"""The scripts of tools/ and benchmarks/, on inputs with known answers."""
