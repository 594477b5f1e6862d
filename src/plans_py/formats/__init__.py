"""One module per file format the pipeline writes, each holding its reader, writer, schema version and
validation, so that a format is defined in one place and no stage imports another stage to read its file.

    dataset.py      the dataset directory (data.hdf5, id.txt, generation.json) of `plans generate`
    specs.py        specs.h5 and its `.summary.json` sidecar, of `plans infer`
    solutions.py    solutions.jsonl and its `.meta.json` sidecar, of `plans solve`
    results.py      results.json, of `plans evaluate`
    run_layout.py   the paths inside a `plans reproduce` run directory

docs/architecture.md, section "File formats", lists them with their schema versions.
"""
