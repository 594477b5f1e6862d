"""plans-py: learning programs from demonstration videos (PLANS, Dang-Nhu, NeurIPS 2020)."""

__version__ = "0.1.0"
