"""Random shooting over seeds × sequences, and the exploration policies."""
