"""Datasets: randomized scenes, the generator that renders many of them as parallel tasks (Dask
or any ``concurrent.futures.Executor``), and the export of a generated dataset."""
