"""A fixed QP sparsity pattern built block by block, for OSQP's in-place updates."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


class SparsityPattern:
    """Collects (row, col) entries block by block; knows where each lands in CSC ``data``."""

    def __init__(self) -> None:
        self.rows: list[np.ndarray] = []
        self.cols: list[np.ndarray] = []
        self.count = 0

    def block(self, row0: int, col0: int, n_rows: int, n_cols: int) -> slice:
        r, c = np.meshgrid(np.arange(n_rows), np.arange(n_cols), indexing="ij")
        return self.entries(row0 + r.ravel(), col0 + c.ravel())

    def entries(self, rows: np.ndarray, cols: np.ndarray) -> slice:
        self.rows.append(np.asarray(rows))
        self.cols.append(np.asarray(cols))
        start = self.count
        self.count += len(rows)
        return slice(start, self.count)

    def build(self, shape: tuple[int, int]) -> tuple[sp.csc_matrix, np.ndarray]:
        """The CSC matrix (all placeholders 1) and ``perm`` with ``csc.data = values[perm]``."""
        rows, cols = np.concatenate(self.rows), np.concatenate(self.cols)
        # Distinct non-zero tags survive the conversion and reveal the CSC order.
        tags = np.arange(1, self.count + 1, dtype=float)
        mat = sp.coo_matrix((tags, (rows, cols)), shape=shape).tocsc()
        if mat.nnz != self.count:
            raise RuntimeError("duplicate entries in the QP sparsity pattern")
        perm = mat.data.astype(np.int64) - 1
        mat.data = np.ones(self.count)
        return mat, perm
