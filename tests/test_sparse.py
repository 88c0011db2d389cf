"""The sparse GPDM (`gpdm.sparse`, ``GPDM(inducing=M)``): exact in the limit, a bound below it,
linear in the frames, and every method of a fitted model."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gpdm
from gpdm import io as model_io
from gpdm.cli import main
from gpdm.objective import dynamics_data, neg_log_posterior_parts, parts_jit, structure
from gpdm.predict import build_predictor, dynamics_moments, pairs_nll, reconstruct
from gpdm.runtime import compute
from gpdm.validate import make_kernel

CASES = {
    "first order": dict(dynamics="linear+rbf", order=1, ard=False, velocity=False),
    "second order ard": dict(dynamics="linear+rbf", order=2, ard=True, velocity=False),
    "velocity rbf": dict(dynamics="rbf", order=1, ard=False, velocity=True),
    "gplvm": dict(dynamics=None, order=1, ard=False, velocity=False),
}


def _problem(case: str, masks=None, lengths=(14, 11), balance=1.0, seed=0):
    """Latents (well spread, so that the noise-free kernels factorise), poses, settings."""
    rng = np.random.default_rng(seed)
    opts = CASES[case]
    kernel = make_kernel(opts["dynamics"], opts["order"], opts["ard"])
    N, d, D = sum(lengths), 2, 4
    X = rng.normal(size=(N, d)) * 1.5
    Y = rng.normal(size=(N, D))
    s = structure(
        lengths,
        kernel,
        velocity=opts["velocity"],
        dt=0.5,
        balance=balance,
        w_prior_variance=1e6,
        masks=masks,
    )
    alpha = jnp.asarray([] if kernel is None else np.linspace(0.4, 1.2, kernel.n_alpha))
    if kernel is not None:
        alpha = alpha.at[-1].set(15.0)
    beta = jnp.asarray([1.3, 0.6, 20.0])
    w = jnp.asarray(rng.uniform(0.5, 2.0, D))
    return jnp.asarray(X), jnp.asarray(Y[s.observed_index()]), alpha, beta, w, s


@pytest.fixture
def no_floor(monkeypatch):
    """The bound without K_uu's constant jitter (`gpdm.sparse.JITTER_FLOOR`): the algebra
    alone, exact in the limit to rounding."""
    monkeypatch.setattr(gpdm.sparse, "JITTER_FLOOR", 0.0)
    jax.clear_caches()
    yield
    jax.clear_caches()


def _at_inputs(X, s):
    """Inducing inputs at the GPs' own inputs: the limit where the bound is exact."""
    U_X = None if s.kernel is None else dynamics_data(X, s)[0]
    return X[s.observed_index()], U_X


@pytest.mark.parametrize("case", list(CASES))
@compute
def test_the_objective_is_exact_when_the_inducing_inputs_are_the_inputs(case, no_floor):
    masks = [np.arange(14) % 5 == 2, np.zeros(11, bool)]
    X, Y, alpha, beta, w, s = _problem(case, masks=masks, balance=2.5)
    exact = parts_jit(X, alpha, beta, w, Y, s)
    sparse = parts_jit(X, alpha, beta, w, Y, s, _at_inputs(X, s))
    for key in ("map", "dynamics", "total"):
        np.testing.assert_allclose(float(sparse[key]), float(exact[key]), rtol=1e-8)

    def total(X, alpha, beta, w, inducing=None):
        return neg_log_posterior_parts(X, alpha, beta, w, Y, s, inducing)["total"]

    U = _at_inputs(X, s)
    grad = jax.jit(jax.grad(total, argnums=(0, 1, 2, 3)))
    g_exact, g_sparse = grad(X, alpha, beta, w), grad(X, alpha, beta, w, U)
    for a, b in zip(g_exact, g_sparse):
        if a.size:
            np.testing.assert_allclose(b, a, rtol=1e-8, atol=1e-8 * float(jnp.abs(a).max()))


@compute
def test_fewer_inducing_inputs_bound_the_exact_objective_from_above():
    X, Y, alpha, beta, w, s = _problem("first order")
    s = dataclasses.replace(s, sparse_method="vfe")  # Titsias's bound (DTC is no bound)
    exact = float(parts_jit(X, alpha, beta, w, Y, s)["total"])
    rng = np.random.default_rng(3)
    Z = dynamics_data(X, s)[0]
    for M in (2, 5, 12):
        U = (X[rng.choice(len(X), M, replace=False)], Z[rng.choice(len(Z), M, replace=False)])
        value = float(parts_jit(X, alpha, beta, w, Y, s, U)["total"])
        assert value >= exact - 1e-9 * abs(exact)
    # anywhere else than at the inputs, but as many: still above
    U = (X + 0.3, Z - 0.2)
    assert float(parts_jit(X, alpha, beta, w, Y, s, U)["total"]) > exact


@pytest.mark.parametrize("case", ["first order", "velocity rbf"])
@compute
def test_dtc_is_the_bound_less_its_trace_term_and_exact_in_the_limit(case, no_floor):
    X, Y, alpha, beta, w, s = _problem(case)
    s, dtc = (dataclasses.replace(s, sparse_method=m) for m in ("vfe", "dtc"))
    exact = parts_jit(X, alpha, beta, w, Y, s)
    at_inputs = parts_jit(X, alpha, beta, w, Y, dtc, _at_inputs(X, s))
    for key in ("map", "dynamics", "total"):
        np.testing.assert_allclose(float(at_inputs[key]), float(exact[key]), rtol=1e-8)
    Z = dynamics_data(X, s)[0]
    U = (X[::3] + 0.1, Z[::2] - 0.1)
    vfe, approx = parts_jit(X, alpha, beta, w, Y, s, U), parts_jit(X, alpha, beta, w, Y, dtc, U)

    def trace_term(K_ff_diag, K_uf, K_uu, noise, m):  # m/(2σ²) tr(K_ff - K_fu K_uu⁻¹ K_uf)
        Q_diag = np.einsum("if,ij,jf->f", K_uf, np.linalg.inv(K_uu), K_uf)
        return m / (2 * noise) * np.sum(K_ff_diag - Q_diag)

    X_np, U_Y = np.asarray(X), np.asarray(U[0])

    def K(A, B):  # the map kernel, naively
        sq = ((A[:, None] - B[None]) ** 2).sum(-1)
        return float(beta[0]) * np.exp(-0.5 * float(beta[1]) * sq)

    map_trace = trace_term(
        np.full(len(X_np), float(beta[0])), K(U_Y, X_np), K(U_Y, U_Y), 1 / float(beta[2]), 4
    )
    kernel = s.kernel
    dyn_trace = trace_term(
        np.asarray(kernel.diag(Z, alpha)),
        np.asarray(kernel.cross(U[1], Z, alpha)),
        np.asarray(kernel.cross(U[1], U[1], alpha)),
        1 / float(alpha[-1]),
        X.shape[1],
    )
    np.testing.assert_allclose(float(vfe["map"] - approx["map"]), map_trace, rtol=1e-7)
    np.testing.assert_allclose(float(vfe["dynamics"] - approx["dynamics"]), dyn_trace, rtol=1e-7)
    assert float(approx["total"]) < float(vfe["total"])


@compute
def test_the_gradient_in_the_inducing_inputs_matches_finite_differences():
    X, Y, alpha, beta, w, s = _problem("first order")
    rng = np.random.default_rng(4)
    Z = dynamics_data(X, s)[0]
    U = (X[::4] + 0.1, Z[::3] - 0.1)

    @jax.jit
    def total(U_Y, U_X):
        return neg_log_posterior_parts(X, alpha, beta, w, Y, s, (U_Y, U_X))["total"]

    grads = jax.jit(jax.grad(total, argnums=(0, 1)))(*U)
    for which in range(2):
        direction = rng.normal(size=U[which].shape)
        h = 1e-6
        shifted = [list(U), list(U)]
        shifted[0][which] = U[which] + h * direction
        shifted[1][which] = U[which] - h * direction
        fd = (float(total(*shifted[0])) - float(total(*shifted[1]))) / (2 * h)
        np.testing.assert_allclose(float(jnp.sum(grads[which] * direction)), fd, rtol=1e-5)


@pytest.mark.parametrize("case", list(CASES))
@compute
def test_with_its_constant_jitter_the_objective_is_still_exact_to_1e8(case):
    masks = [np.arange(14) % 5 == 2, np.zeros(11, bool)]
    X, Y, alpha, beta, w, s = _problem(case, masks=masks, balance=2.5)
    exact = float(parts_jit(X, alpha, beta, w, Y, s)["total"])
    sparse = float(parts_jit(X, alpha, beta, w, Y, s, _at_inputs(X, s))["total"])
    np.testing.assert_allclose(sparse, exact, rtol=1e-8)


@pytest.mark.parametrize("case", ["first order", "second order ard"])
@compute
def test_predictions_are_exact_when_the_inducing_inputs_are_the_inputs(case, no_floor):
    X, Y, alpha, beta, w, s = _problem(case)
    mean = np.zeros(Y.shape[1])
    exact = build_predictor(X, Y, alpha, beta, w, mean, s)
    sparse = build_predictor(X, Y, alpha, beta, w, mean, s, _at_inputs(X, s))
    grid = jnp.asarray(np.random.default_rng(5).normal(size=(9, X.shape[1])))
    for a, b in zip(reconstruct(exact, grid), reconstruct(sparse, grid)):
        np.testing.assert_allclose(b, a, rtol=1e-7, atol=1e-9)
    ds = s.dynamics_only()
    Z = jnp.asarray(np.random.default_rng(6).normal(size=(7, s.order * X.shape[1])))
    for a, b in zip(dynamics_moments(exact, ds, Z), dynamics_moments(sparse, ds, Z)):
        np.testing.assert_allclose(b, a, rtol=1e-7, atol=1e-9)
    path = grid[:6]
    np.testing.assert_allclose(
        float(pairs_nll(sparse, ds, path)[0]), float(pairs_nll(exact, ds, path)[0]), rtol=1e-7
    )


@compute
def test_no_frames_by_frames_matrix_is_formed():
    """200,000 frames: one N x N matrix would take 320 GB, more than this machine has, so
    the value and gradient exist only if none is formed (memory O(N M))."""
    N, d, D, M = 200_000, 2, 3, 8
    t = np.arange(N) * 0.05
    X = jnp.asarray(np.column_stack([np.cos(t), np.sin(t)]))
    Y = jnp.asarray(np.column_stack([np.cos(t), np.sin(2 * t), np.cos(3 * t)]))
    s = structure(
        [N],
        make_kernel("linear+rbf", 1, False),
        velocity=False,
        dt=1.0,
        balance=1.0,
        w_prior_variance=1e6,
        masks=None,
    )
    U = (X[:: N // M][:M], X[:: N // M][:M])
    alpha, beta = jnp.asarray([0.5, 1.0, 0.1, 100.0]), jnp.asarray([1.0, 1.0, 100.0])

    def total(X, U):
        return neg_log_posterior_parts(X, alpha, beta, jnp.ones(D), Y, s, U)["total"]

    value, grads = jax.jit(jax.value_and_grad(total, argnums=(0, 1)))(X, U)
    assert np.isfinite(float(value)) and np.all(np.isfinite(np.asarray(grads[0])))
    assert grads[0].shape == (N, d)


@pytest.fixture(scope="module")
def walk():
    motion = gpdm.datasets.synthetic_walk(n_frames=90, fps=30.0, seed=3)
    encoder = gpdm.mocap.PoseEncoder("nips62")
    return encoder.fit_transform(motion), encoder


@pytest.fixture(scope="module")
def sparse_model(walk):
    Y, _ = walk
    return gpdm.GPDM(inducing=12, max_iter=60).fit(Y)


def test_a_sparse_fit_learns_its_inducing_inputs_and_every_method_works(sparse_model, walk):
    Y, _ = walk
    m = sparse_model
    U_Y, U_X = m.inducing_
    assert U_Y.shape == (12, 3) and U_X.shape == (12, 3)
    assert np.isfinite(m.value_) and m.value_ < m.history_[0]
    x = m.X_[0][-1]
    assert np.all(np.isfinite(m.simulate(x, 20)))
    mean, var = m.reconstruct(m.X_[0])
    assert np.all(var > 0) and np.sqrt(np.mean((mean - Y) ** 2)) < np.std(Y)
    assert m.sample(x, 5, 2, seed=0).shape == (2, 5, 3)
    assert m.optimize_trajectory(x_start=x, n_steps=6).shape == (6, 3)
    assert m.infer_latents(Y[:20]).shape == (20, 3)
    assert m.forecast(Y[:20], 4).shape == (4, Y.shape[1])
    lost = np.zeros(len(Y), bool)
    lost[30:40] = True
    filled = m.fill_missing(np.where(lost[:, None], np.nan, Y), lost)
    assert np.all(np.isfinite(filled)) and np.array_equal(filled[~lost], Y[~lost])


def test_a_new_sequence_is_filled_as_one_more_sparse_training_sequence(sparse_model, walk):
    """The map of a sparse model is given a new sequence's observed poses through its
    inducing inputs, as the sparse model with that sequence among its training data is."""
    Y, _ = walk
    m = sparse_model
    new = Y[40:80] + 0.5  # another posture
    lost = np.zeros(len(new), bool)
    lost[12:22] = True
    X_new = m.infer_latents(new, missing=lost)
    settings = {k: m.get_params()[k] for k in ("inducing", "sparse_method", "learning")}
    joined = gpdm.GPDM.from_state(
        [Y, new],
        [m.X_[0], X_new],
        m.alpha_,
        m.beta_,
        m.w_,
        mean=m.mean_,
        missing=[np.zeros(len(Y), bool), lost],
        inducing_inputs=m.inducing_,
        **settings,
    )
    np.testing.assert_allclose(
        m.fill_missing(new, lost), joined.fill_missing(new, lost), rtol=1e-8, atol=1e-9
    )


def test_a_sparse_model_round_trips_through_its_file(tmp_path, sparse_model):
    sparse_model.save(tmp_path / "s.gpdm")
    back = gpdm.GPDM.load(tmp_path / "s.gpdm")
    assert back.neg_log_posterior() == sparse_model.neg_log_posterior()
    for a, b in zip(back.inducing_, sparse_model.inducing_):
        np.testing.assert_array_equal(a, b)
    x = sparse_model.X_[0][-1]
    np.testing.assert_array_equal(back.simulate(x, 10), sparse_model.simulate(x, 10))


def test_an_older_reader_refuses_a_sparse_model_file(tmp_path, sparse_model, monkeypatch):
    sparse_model.save(tmp_path / "s.gpdm")
    monkeypatch.setattr(model_io, "FORMAT_VERSION", 3)
    with pytest.raises(model_io.ModelFileError, match=r"format version 5.*Upgrade gpdm"):
        model_io.load_model(tmp_path / "s.gpdm")


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        (dict(inducing=0), "inducing: expected"),
        (dict(inducing=2.5), "inducing: expected"),
        (dict(inducing=100), "inducing=100: expected at most as many inducing points"),
        (dict(inducing=8, learning="two_stage"), "does not support learning='two_stage'"),
        (dict(inducing=8, w_update="closed_form"), "does not support w_update='closed_form'"),
        (dict(sparse_method="dtc"), "sparse_method='dtc': applies to a sparse model"),
        (dict(inducing=8, sparse_method="fitc"), "sparse_method: expected one of 'vfe', 'dtc'"),
    ],
)
def test_bad_inducing_settings_are_clear_errors(walk, settings, message):
    Y, _ = walk
    with pytest.raises(gpdm.InputError, match=message):
        gpdm.GPDM(max_iter=2, **settings).fit(Y[:60])


@compute
def test_collapsed_inducing_inputs_act_as_one(sparse_model):
    """Inducing inputs that all coincide make K_uu singular; its constant jitter factorises it
    and the model is the one with that single inducing input."""
    state = sparse_model.state_
    U_Y, U_X = state.inducing
    X, Y_obs = np.concatenate(state.X), np.concatenate(state.Y)
    args = (X, Y_obs, state.alpha, state.beta, state.w, state.mean, state.structure)
    many = build_predictor(*args, (np.repeat(U_Y[:1], len(U_Y), axis=0), U_X))
    one = build_predictor(*args, (U_Y[:1], U_X))
    points = jnp.asarray(X[::7])
    (mean_one, var_one), (mean_many, var_many) = (reconstruct(p, points) for p in (one, many))
    np.testing.assert_allclose(mean_many, mean_one, rtol=1e-5, atol=1e-8)
    # the variance goes through K_uu⁻¹ of condition 1e10 (the jitter): rounding of about
    # 1e-6 of the prior variance β1 + 1/β3
    prior = state.beta[0] + 1.0 / state.beta[2]
    np.testing.assert_allclose(var_many, var_one, rtol=0, atol=1e-5 * prior)


def test_the_sparse_method_is_stored_resolved_and_older_files_mean_the_bound():
    assert gpdm.Settings(inducing=8).sparse_method == "vfe"  # under the well-posed default
    for learning in ("map", "balanced", "fixed"):
        dtc = gpdm.Settings(inducing=8, learning=learning).sparse_method
        assert dtc == gpdm.sparse.DEFAULT_SPARSE_METHOD == "dtc"
    assert gpdm.Settings().sparse_method is None  # an exact model has none
    # a sparse model saved before sparse_method existed learned with Titsias's bound
    assert gpdm.Settings.from_json({"inducing": 8}).sparse_method == "vfe"
    assert gpdm.Settings.from_json({"inducing": 8, "sparse_method": "dtc"}).sparse == "dtc"


def test_a_dtc_model_with_a_long_gap_falls_back_to_an_exact_first_stage(walk):
    # the first stage (every second frame) has fewer frames than inducing points: exact
    Y, _ = walk
    missing = np.zeros(len(Y), bool)
    missing[30:60] = True
    model = gpdm.GPDM(inducing=40, sparse_method="dtc", max_iter=5).fit(Y, missing=missing)
    assert model.settings().sparse == "dtc" and len(model.inducing_[0]) == 40
    assert np.all(np.isfinite(model.fill_missing(Y, missing)))


def test_the_command_fits_a_sparse_model(tmp_path, capsys, walk):
    Y, _ = walk
    np.savetxt(tmp_path / "walk.csv", Y, delimiter=",")
    argv = ["fit", str(tmp_path / "walk.csv"), "--inducing", "10", "--max-iter", "5"]
    assert main([*argv, "-o", str(tmp_path / "s.gpdm")]) == 0
    assert main(["info", str(tmp_path / "s.gpdm")]) == 0
    out = capsys.readouterr().out
    # the well-posed default learning's sparse method is Titsias's bound
    assert "GPs: sparse (Titsias's variational bound), 10 inducing points each" in out
    assert main([*argv[:2], "--inducing", "0", "-o", str(tmp_path / "t.gpdm")]) == 2
    # DTC: the setting reaches the fit, the file and gpdm info
    assert main([*argv, "--sparse-method", "dtc", "-o", str(tmp_path / "v.gpdm")]) == 0
    assert main(["info", str(tmp_path / "v.gpdm")]) == 0
    assert "GPs: sparse (DTC), 10 inducing" in capsys.readouterr().out
    model = gpdm.GPDM.load(tmp_path / "s.gpdm")
    assert model.settings().sparse_method == "vfe"  # stored resolved
    state = model.state_
    settings = {k: v for k, v in state.settings.to_json().items() if k != "latent_dim"}
    again = gpdm.GPDM.from_state(
        Y,
        state.X,
        state.alpha,
        state.beta,
        state.w,
        inducing_inputs=state.inducing,
        **settings,
    )
    assert again.neg_log_posterior() == pytest.approx(model.neg_log_posterior(), rel=1e-12)
    dtc = gpdm.GPDM.from_state(  # the same parameters under DTC
        Y,
        state.X,
        state.alpha,
        state.beta,
        state.w,
        inducing_inputs=state.inducing,
        **(settings | {"sparse_method": "dtc"}),
    )
    assert model.neg_log_posterior() > dtc.neg_log_posterior()  # the bound's trace term, > 0


@pytest.mark.parametrize("case", ["first order", "second order ard"])
@compute
def test_the_jax_factorisation_of_the_gpu_path_equals_lapack_on_cpu(case, monkeypatch):
    """The exact objective and its gradient through JAX's own Cholesky (what runs when the
    default device is a GPU) equal the LAPACK host path's, forced here on the CPU."""
    from gpdm import linalg

    X, Y, alpha, beta, w, s = _problem(case)

    def total(X, alpha, beta):
        return neg_log_posterior_parts(X, alpha, beta, w, Y, s)["total"]

    host_value, host_grads = jax.jit(jax.value_and_grad(total, argnums=(0, 1, 2)))(X, alpha, beta)
    monkeypatch.setattr(linalg, "on_accelerator", lambda: True)
    jax.clear_caches()
    try:
        value, grads = jax.jit(jax.value_and_grad(total, argnums=(0, 1, 2)))(X, alpha, beta)
        bad = linalg.logdet_inverse(jnp.asarray([[1.0, 2.0], [2.0, 1.0]]))  # not PD
        collapsed = linalg.logdet_inverse(jnp.ones((3, 3)))  # singular: jitter
    finally:
        jax.clear_caches()
    np.testing.assert_allclose(float(value), float(host_value), rtol=1e-10)
    for a, b in zip(host_grads, grads):
        np.testing.assert_allclose(b, a, rtol=1e-10, atol=1e-10 * float(jnp.abs(a).max()))
    assert float(bad[0]) == np.inf and np.isinf(float(bad[2]))
    assert np.isfinite(float(collapsed[0])) and 0 < float(collapsed[2]) <= 1e-6


def test_from_state_builds_a_sparse_model_and_checks_its_inducing_inputs(sparse_model):
    m = sparse_model
    values = (m.Y_, m.X_, m.alpha_, m.beta_, m.w_, m.mean_)
    Y = [y + m.mean_ for y in m.Y_]
    again = gpdm.GPDM.from_state(Y, *values[1:], inducing_inputs=m.inducing_, inducing=12)
    assert again.neg_log_posterior() == pytest.approx(m.neg_log_posterior(), rel=1e-12)
    with pytest.raises(gpdm.InputError, match="needs its inducing inputs"):
        gpdm.GPDM.from_state(Y, *values[1:], inducing=12)
    with pytest.raises(gpdm.InputError, match="given for an exact model"):
        gpdm.GPDM.from_state(Y, *values[1:], inducing_inputs=m.inducing_)
    with pytest.raises(gpdm.InputError, match=r"U_X: expected 12 finite inducing inputs"):
        bad = (m.inducing_[0], m.inducing_[1][:5])
        gpdm.GPDM.from_state(Y, *values[1:], inducing_inputs=bad, inducing=12)
