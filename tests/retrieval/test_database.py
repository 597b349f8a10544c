import numpy as np
import pytest

from locbench.errors import InvalidInputError, LocalizerError
from locbench_retrieval.database import (BACKENDS, DescriptorDatabase, DescriptorDatabaseError,
                                         choose_backend)


def _poses(m: int) -> np.ndarray:
    poses = np.tile(np.eye(4), (m, 1, 1))
    poses[:, 0, 3] = np.arange(m)
    return poses


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("dim", [3, 64])
def test_search_matches_exhaustive_sort(backend, dim):
    rng = np.random.default_rng(dim)
    base = rng.standard_normal((500, dim)).astype(np.float32)
    queries = rng.standard_normal((7, dim)).astype(np.float32)
    db = DescriptorDatabase(base, _poses(500), backend=backend)
    distances, indices = db.search(queries, 10)
    exact = np.linalg.norm(queries[:, None, :] - base[None], axis=2)
    expected = np.argsort(exact, axis=1)[:, :10]
    np.testing.assert_array_equal(indices, expected)
    np.testing.assert_allclose(distances, np.take_along_axis(exact, expected, 1), rtol=1e-4, atol=1e-4)
    assert distances.dtype == np.float32 and indices.dtype == np.int64


def test_single_query_and_k_larger_than_database():
    db = DescriptorDatabase(np.eye(4, dtype=np.float32), _poses(4))
    distances, indices = db.search(np.array([0, 1, 0, 0], np.float32), 10)
    assert indices.shape == (1, 4) and indices[0, 0] == 1 and distances[0, 0] == pytest.approx(0.0)


def test_brute_force_chunks_give_the_same_answer(monkeypatch):
    import locbench_retrieval.database as database

    rng = np.random.default_rng(1)
    base, queries = rng.random((300, 8), np.float32), rng.random((50, 8), np.float32)
    expected = DescriptorDatabase(base, _poses(300), backend="brute").search(queries, 5)[1]
    monkeypatch.setattr(database, "BRUTE_FORCE_CHUNK_ENTRIES", 600)  # 2 queries per chunk
    got = DescriptorDatabase(base, _poses(300), backend="brute").search(queries, 5)[1]
    np.testing.assert_array_equal(got, expected)


def test_storage_bytes_exact_and_save_load_round_trip(tmp_path):
    rng = np.random.default_rng(2)
    base = rng.random((40, 16), np.float32)
    extra = rng.random((40, 3, 5), np.float32)
    db = DescriptorDatabase(base, _poses(40), extras={"grid": extra})
    assert db.storage_bytes() == 40 * 16 * 4 + 40 * 12 * 8 + 40 * 15 * 4
    db.save(tmp_path / "db.npz")
    file_size = (tmp_path / "db.npz").stat().st_size
    assert db.storage_bytes() <= file_size < db.storage_bytes() + 3 * 1024
    loaded = DescriptorDatabase.load(tmp_path / "db.npz")
    np.testing.assert_array_equal(loaded.descriptors, base)
    np.testing.assert_array_equal(loaded.poses, db.poses)
    np.testing.assert_array_equal(loaded.extras["grid"], extra)
    assert loaded.storage_bytes() == db.storage_bytes()
    assert [p.name for p in tmp_path.iterdir()] == ["db.npz"]  # no temporary left behind


def test_auto_backend_follows_the_measured_rule():
    assert choose_backend(100_000, 256) == "brute"
    assert choose_backend(1_000, 256) == "brute"
    assert choose_backend(100_000, 20) == "cKDTree"
    assert choose_backend(500, 20) == "brute"
    db = DescriptorDatabase(np.zeros((5000, 20), np.float32), _poses(5000))
    assert db.backend == "cKDTree"


def test_malformed_inputs_raise_typed_errors(tmp_path):
    with pytest.raises(DescriptorDatabaseError, match="non-empty"):
        DescriptorDatabase(np.zeros((0, 4), np.float32), np.zeros((0, 4, 4)))
    with pytest.raises(DescriptorDatabaseError, match="poses"):
        DescriptorDatabase(np.zeros((3, 4), np.float32), _poses(2))
    with pytest.raises(DescriptorDatabaseError, match="NaN"):
        DescriptorDatabase(np.full((3, 4), np.nan, np.float32), _poses(3))
    with pytest.raises(DescriptorDatabaseError, match="backend"):
        DescriptorDatabase(np.zeros((3, 4), np.float32), _poses(3), backend="faiss")
    db = DescriptorDatabase(np.zeros((3, 4), np.float32), _poses(3))
    with pytest.raises(InvalidInputError, match="D = 4"):
        db.search(np.zeros(5, np.float32), 1)
    with pytest.raises(InvalidInputError, match="NaN"):
        db.search(np.full(4, np.nan, np.float32), 1)
    (tmp_path / "bad.npz").write_bytes(b"not a zip file")
    with pytest.raises(DescriptorDatabaseError, match="bad.npz"):
        DescriptorDatabase.load(tmp_path / "bad.npz")
    (tmp_path / "cut.npz").write_bytes(b"PK\x03\x04 truncated zip")
    with pytest.raises(DescriptorDatabaseError, match="cut.npz"):
        DescriptorDatabase.load(tmp_path / "cut.npz")
    assert issubclass(DescriptorDatabaseError, LocalizerError)
