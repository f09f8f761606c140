"""A fitted regression-tree ensemble as plain arrays: saved without pickle, evaluated with numpy.

scikit-learn fits the static OTP's trees (`estimators.otp.static_otp`); its models can only be
stored by pickling, which this project never does. So the fitted trees are copied out through
each tree's public structure (`tree_.children_left`, `children_right`, `feature`, `threshold`,
`value`: the attributes scikit-learn documents in "Understanding the decision tree
structure") into flat arrays that an NPZ file holds, and evaluated here. The evaluation is the
same arithmetic as scikit-learn's: a sample goes left when ``float32(x[feature]) <= threshold``
(its trees see float32 features), and the ensemble's mean adds the trees one by one in order
and divides once, as `ForestRegressor.predict` does, so the predictions are bit-identical
(`tests/test_static_otp.py` checks that against scikit-learn). It also means that neither
loading a model nor running the engine imports scikit-learn.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from sklearn.ensemble import ExtraTreesRegressor, RandomForestRegressor

__all__ = ["TreeEnsemble"]

_LEAF = -1  # scikit-learn's TREE_LEAF: a node without children


@dataclass(frozen=True)
class TreeEnsemble:
    """Every tree's nodes, concatenated; node indices are global (tree offsets added).

    Attributes:
        left: left child of each node, shape (N,), int64; -1 at a leaf.
        right: right child, shape (N,), int64; -1 at a leaf.
        feature: feature tested at each node, shape (N,), int64 (0 at leaves, unused).
        threshold: split threshold, shape (N,), float64 (go left when x <= threshold).
        value: mean target of each node's training samples, shape (N, outputs), float64.
        roots: index of each tree's root node, shape (T,), int64.
        depth: the deepest leaf's depth over all trees (traversal steps needed).
    """

    left: np.ndarray
    right: np.ndarray
    feature: np.ndarray
    threshold: np.ndarray
    value: np.ndarray
    roots: np.ndarray
    depth: int

    @classmethod
    def from_sklearn(cls, ensemble: ExtraTreesRegressor | RandomForestRegressor) -> TreeEnsemble:
        """Copy a fitted multi-output forest's trees (public `tree_` attributes only)."""
        lefts, rights, features, thresholds, values, roots = [], [], [], [], [], []
        offset, depth = 0, 0
        for estimator in ensemble.estimators_:
            tree = estimator.tree_
            left = tree.children_left.astype(np.int64)
            right = tree.children_right.astype(np.int64)
            is_leaf = left == _LEAF
            lefts.append(np.where(is_leaf, _LEAF, left + offset))
            rights.append(np.where(is_leaf, _LEAF, right + offset))
            features.append(np.where(is_leaf, 0, tree.feature).astype(np.int64))
            thresholds.append(tree.threshold.astype(np.float64))
            values.append(tree.value[:, :, 0].astype(np.float64))
            roots.append(offset)
            offset += left.size
            depth = max(depth, int(tree.max_depth))
        return cls(
            np.concatenate(lefts),
            np.concatenate(rights),
            np.concatenate(features),
            np.concatenate(thresholds),
            np.concatenate(values),
            np.asarray(roots, dtype=np.int64),
            depth,
        )

    @property
    def n_trees(self) -> int:
        return int(self.roots.size)

    def per_tree(self, x: np.ndarray) -> np.ndarray:
        """Each tree's prediction of rows `x`, shape (n, f) -> (T, n, outputs).

        All trees and rows descend together, one level per step (the deepest leaf bounds the
        steps); a sample that reached its leaf stays there.
        """
        x32 = np.asarray(x, dtype=np.float32).astype(np.float64)  # what the trees were fitted on
        rows = np.arange(x32.shape[0])[None, :]
        node = np.repeat(self.roots[:, None], x32.shape[0], axis=1)  # (T, n)
        for _ in range(self.depth):
            left = self.left[node]
            inner = left != _LEAF
            if not inner.any():
                break
            go_left = x32[rows, self.feature[node]] <= self.threshold[node]
            node = np.where(inner, np.where(go_left, left, self.right[node]), node)
        return self.value[node]

    def predict(self, x: np.ndarray) -> np.ndarray:
        """The ensemble's mean prediction, shape (n, f) -> (n, outputs), summed in tree order."""
        per_tree = self.per_tree(x)
        total = np.zeros(per_tree.shape[1:])
        for prediction in per_tree:
            total += prediction
        total /= self.n_trees
        return total

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Arrays for an NPZ file (see `from_arrays`); indices stored as int32 (half the bytes)."""
        return {
            "left": self.left.astype(np.int32),
            "right": self.right.astype(np.int32),
            "feature": self.feature.astype(np.int32),
            "threshold": self.threshold,
            "value": self.value,
            "roots": self.roots,
            "depth": np.array(self.depth),
        }

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], source: str) -> TreeEnsemble:
        """Rebuild from `to_arrays`' output, checking shapes and indices.

        Raises:
            ValueError: naming `source` and the array that is wrong.
        """
        try:
            left, right, feature = (np.asarray(arrays[k], dtype=np.int64) for k in ("left", "right", "feature"))
            threshold = np.asarray(arrays["threshold"], dtype=np.float64)
            value = np.asarray(arrays["value"], dtype=np.float64)
            roots = np.asarray(arrays["roots"], dtype=np.int64)
            depth = int(arrays["depth"])
        except KeyError as err:
            raise ValueError(
                f"{source}: missing array {err.args[0]!r} (expected left, right, feature, threshold, value, roots, depth)"
            ) from None
        n = left.size
        if not (left.shape == right.shape == feature.shape == threshold.shape == (n,)) or value.ndim != 2 or value.shape[0] != n:
            raise ValueError(f"{source}: expected node arrays of one length and value of shape (nodes, outputs)")
        if roots.ndim != 1 or roots.size == 0 or roots.min() < 0 or roots.max() >= n:
            raise ValueError(f"{source}: roots: expected tree root indices within the {n} nodes")
        inner = left != _LEAF
        if (inner & ((left < 0) | (left >= n) | (right < 0) | (right >= n))).any() or ((right == _LEAF) != ~inner).any():
            raise ValueError(f"{source}: left / right: expected child indices within the {n} nodes, -1 at leaves")
        if not (np.isfinite(threshold[inner]).all() and np.isfinite(value).all()) or depth < 0:
            raise ValueError(f"{source}: expected finite thresholds and values and a non-negative depth")
        return cls(left, right, feature, threshold, value, roots, depth)
