"""What every stage runs on, and none of the science: atomic files (files), provenance records
(provenance), one writer per output and processes that die with their parent (locks, processes),
logging (logs), and config files read and checked (config_files, config_values). Nothing here imports
another package of plans_py."""
