// L4V's training rollout and its exact gradient, one scenario at a time (l4v_fast.py).
//
// For each scenario (row) of the batch: its closed-loop training rollout through the
// world model until its own completion (or the slot cap), its loss terms summed in double,
// then the adjoint of the rollout, last slot to first, accumulating the gradient of the
// scenario's loss with respect to its own network.  The arithmetic is that of
// l4v_loss.training_loss and its backward pass (l4v docstring: the loss terms), written out:
//
//   obs  = [q, users - q, d]                      (world.observe)
//   out  = MLP(obs)   (ReLU trunk, linear head)   (nets.BatchedMLP)
//   th   = pi tanh(out0),  v = v_max sigmoid(out1)
//   q'   = q + v (cos th, sin th)
//   d'   = max(d - tau log1p(eta xi / (sigma2 max(|w - q'|^2, delta)^(nu/2))), 0)
//   cost = sum d' + pp relu(|q'_x| + |q'_y| - L)
//
// A scenario's rows never mix with another's: no slot-row is spent after a scenario has
// finished, and a row's numbers do not depend on the batch it is in.  Sums are taken in the
// order written (no -ffast-math, no FMA contraction), so the results depend only on the
// inputs, the compiler's IEEE arithmetic and the C library's transcendental functions.

#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

namespace {

constexpr int MAXL = 8;   // layers at most

struct Params {
    int64_t B, N, slots, layers;
    const int64_t* dims;      // layers + 1 sizes: in, hidden..., out (out = 2)
    double v_max, tau, delta, sigma2, eta, area, thr, half_nu, pp, c_v, preact_l2;
    // energy model (energy.ROTARY_WING)
    double P0, Pi, U_tip, v0, d0, rho, s, A;
};

template <typename T>
inline void power_and_slope(const Params& p, T v, double& P, double& dP) {
    // energy.propulsion_power at c_v v, and its derivative with respect to v
    const double vb = p.c_v * (double)v, v2 = vb * vb;
    const double v04 = p.v0 * p.v0 * p.v0 * p.v0, v02 = p.v0 * p.v0;
    const double root = std::sqrt(1.0 + v2 * v2 / (4.0 * v04));
    const double induced = std::sqrt(root - v2 / (2.0 * v02));
    const double k = 0.5 * p.d0 * p.rho * p.s * p.A;
    P = p.P0 * (1.0 + 3.0 * v2 / (p.U_tip * p.U_tip)) + p.Pi * induced + k * v2 * vb;
    const double dv2 = 2.0 * vb;
    const double droot = (2.0 * v2 * dv2) / (4.0 * v04) / (2.0 * root);
    const double dinduced = (droot - dv2 / (2.0 * v02)) / (2.0 * induced);
    dP = (p.P0 * 3.0 * dv2 / (p.U_tip * p.U_tip) + p.Pi * dinduced + k * 3.0 * v2) * p.c_v;
}

// y[o] = b[o] + sum_i x[i] W[i, o]  (W row-major [in, out]); zero inputs are skipped
template <typename T>
inline void affine(const T* x, const T* W, const T* b, T* y, int64_t in, int64_t out) {
    for (int64_t o = 0; o < out; ++o) y[o] = 0;
    for (int64_t i = 0; i < in; ++i) {
        const T xi = x[i];
        if (xi == 0) continue;
        const T* w = W + i * out;
        for (int64_t o = 0; o < out; ++o) y[o] += xi * w[o];
    }
    for (int64_t o = 0; o < out; ++o) y[o] += b[o];
}

// gx[i] = sum_o g[o] W[i, o], in eight interleaved partial sums (vectorisable, fixed order)
template <typename T>
inline void affine_t(const T* g, const T* W, T* gx, int64_t in, int64_t out) {
    const int64_t o8 = out - out % 8;
    for (int64_t i = 0; i < in; ++i) {
        const T* w = W + i * out;
        T acc[8] = {0, 0, 0, 0, 0, 0, 0, 0};
        for (int64_t o = 0; o < o8; o += 8)
            for (int l = 0; l < 8; ++l) acc[l] += g[o + l] * w[o + l];
        T sum = ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]));
        for (int64_t o = o8; o < out; ++o) sum += g[o] * w[o];
        gx[i] = sum;
    }
}

template <typename T>
void run_row(const Params& p, int64_t r, const T* const* W, const T* const* b, const T* users_all,
             const T* start, const T* demand, const T* xi_all, double scale, double gamma, double beta,
             double* terms_out, double* loss_out, T* const* dW, T* const* db, bool grad) {
    const int64_t N = p.N, L = p.layers, S = p.dims[0];
    const T* Wr[MAXL];
    const T* br[MAXL];
    T* dWr[MAXL];
    T* dbr[MAXL];
    int64_t width = 0, hidden_total = 0;
    for (int64_t k = 0; k < L; ++k) {
        const int64_t in = p.dims[k], out = p.dims[k + 1];
        Wr[k] = W[k] + r * in * out;
        br[k] = b[k] + r * out;
        if (grad) { dWr[k] = dW[k] + r * in * out; dbr[k] = db[k] + r * out; }
        if (out > width) width = out;
        if (in > width) width = in;
        if (k > 0) hidden_total += in;   // the trunk's outputs, stored per slot
    }
    const T* users = users_all + r * N * 2;
    const T* xi = xi_all ? xi_all + r * p.slots * N : nullptr;

    // per slot: the observation, every hidden layer's output, the head's pre-activations,
    // the position and backlog before the slot
    std::vector<T> obs_s, hid_s, z_s, sg_s, q_s, d_s;
    const int64_t cap = p.slots;
    obs_s.reserve(cap * S);
    hid_s.reserve(cap * hidden_total);
    z_s.reserve(cap); sg_s.reserve(cap); q_s.reserve(cap * 2); d_s.reserve(cap * N);

    std::vector<T> q(2), d(N), obs(S), bufa(width), bufb(width);
    q[0] = start[r * 2]; q[1] = start[r * 2 + 1];
    for (int64_t i = 0; i < N; ++i) d[i] = demand[r * N + i];
    double executed = 0, stage = 0, preact = 0, smooth = 0, energy = 0;
    T hprev = 0;
    const T pi = (T)M_PI;
    int64_t t = 0;
    for (; t < p.slots; ++t) {
        obs[0] = q[0]; obs[1] = q[1];
        for (int64_t i = 0; i < N; ++i) {
            obs[2 + 2 * i] = users[2 * i] - q[0];
            obs[3 + 2 * i] = users[2 * i + 1] - q[1];
            obs[2 + 2 * N + i] = d[i];
        }
        obs_s.insert(obs_s.end(), obs.begin(), obs.end());
        q_s.insert(q_s.end(), q.begin(), q.end());
        d_s.insert(d_s.end(), d.begin(), d.end());
        const T* x = obs.data();
        T* y = bufa.data();
        for (int64_t k = 0; k < L; ++k) {
            affine(x, Wr[k], br[k], y, p.dims[k], p.dims[k + 1]);
            if (k < L - 1) {
                for (int64_t o = 0; o < p.dims[k + 1]; ++o) if (y[o] < 0) y[o] = 0;   // relu (NaN stays NaN)
                hid_s.insert(hid_s.end(), y, y + p.dims[k + 1]);
            }
            x = y;
            y = (y == bufa.data()) ? bufb.data() : bufa.data();
        }
        const T z = x[0];
        const T sg = (T)1 / ((T)1 + std::exp(-x[1]));
        z_s.push_back(z);
        sg_s.push_back(sg);
        const T speed = (T)p.v_max * sg;
        const T th = pi * std::tanh(z);
        q[0] = q[0] + speed * std::cos(th);
        q[1] = q[1] + speed * std::sin(th);
        T dsum = 0;
        for (int64_t i = 0; i < N; ++i) {
            const T rx = users[2 * i] - q[0], ry = users[2 * i + 1] - q[1];
            T dist2 = rx * rx + ry * ry;
            if (dist2 < (T)p.delta) dist2 = (T)p.delta;
            const T path = p.half_nu == 1.0 ? dist2 : std::pow(dist2, (T)p.half_nu);
            T snr = (T)p.eta / ((T)p.sigma2 * path);
            if (xi) snr *= xi[t * N + i];
            T dn = d[i] - (T)p.tau * std::log1p(snr);
            d[i] = dn > 0 ? dn : (T)0;
            dsum += d[i];
        }
        double cost = (double)dsum;
        if (p.pp != 0) {
            const double a = (double)(std::fabs(q[0]) + std::fabs(q[1])) - p.area;
            if (a > 0) cost += p.pp * a;
        }
        executed += 1;
        stage += cost;
        preact += (double)z * (double)z;
        if (t > 0) smooth += ((double)th - (double)hprev) * ((double)th - (double)hprev);
        if (gamma != 0) {
            double P, dP;
            power_and_slope(p, speed, P, dP);
            energy += P * p.tau;
        }
        hprev = th;
        if ((double)dsum < p.thr) { ++t; break; }
    }
    const int64_t T_ = t;
    const double c_smooth = beta != 0 ? beta / (executed - 1 > 1 ? executed - 1 : 1) : 0.0;
    double loss = scale * stage + p.preact_l2 * preact + c_smooth * smooth;
    if (gamma != 0) loss += gamma * energy;
    terms_out[r * 5 + 0] = executed;
    terms_out[r * 5 + 1] = stage;
    terms_out[r * 5 + 2] = preact;
    terms_out[r * 5 + 3] = smooth;
    terms_out[r * 5 + 4] = energy;
    loss_out[r] = loss;
    if (!grad) return;

    // the adjoint, last slot to first: lq, ld w.r.t. the state after the slot, lth w.r.t.
    // the slot's heading through the next slot's smoothness term
    std::vector<T> lq(2, 0), ld(N, 0), ldp(N), gx(width), g(width);
    T lth = 0;
    for (int64_t s = T_ - 1; s >= 0; --s) {
        const T* qs = &q_s[s * 2];
        const T* ds = &d_s[s * N];
        const T zs = z_s[s], sgs = sg_s[s];
        const T speed = (T)p.v_max * sgs;
        const T tz = std::tanh(zs);
        const T th = pi * tz;
        const T cth = std::cos(th), sth = std::sin(th);
        const T qn0 = qs[0] + speed * cth, qn1 = qs[1] + speed * sth;
        const T ws = (T)scale;
        for (int64_t i = 0; i < N; ++i) ld[i] += ws;
        if (p.pp != 0) {
            const double a = (double)(std::fabs(qn0) + std::fabs(qn1)) - p.area;
            if (a > 0) {
                const T c = (T)(scale * p.pp);
                lq[0] += c * (qn0 > 0 ? (T)1 : qn0 < 0 ? (T)-1 : (T)0);
                lq[1] += c * (qn1 > 0 ? (T)1 : qn1 < 0 ? (T)-1 : (T)0);
            }
        }
        for (int64_t i = 0; i < N; ++i) {
            const T rx = users[2 * i] - qn0, ry = users[2 * i + 1] - qn1;
            const T r2 = rx * rx + ry * ry;
            const T dist2 = r2 < (T)p.delta ? (T)p.delta : r2;
            const T path = p.half_nu == 1.0 ? dist2 : std::pow(dist2, (T)p.half_nu);
            T snr = (T)p.eta / ((T)p.sigma2 * path);
            if (xi) snr *= xi[s * N + i];
            const T dd = ds[i] - (T)p.tau * std::log1p(snr);
            const T ldd = dd >= 0 ? ld[i] : (T)0;
            ldp[i] = ldd;
            const T lsnr = -(T)p.tau * ldd / ((T)1 + snr);
            const T ldist = r2 >= (T)p.delta ? lsnr * (T)(-p.half_nu) * snr / dist2 : (T)0;
            lq[0] -= (T)2 * rx * ldist;      // rel = users - q'
            lq[1] -= (T)2 * ry * ldist;
        }
        T lspeed = lq[0] * cth + lq[1] * sth;
        T lth_s = lth + speed * (lq[1] * cth - lq[0] * sth);
        lth = 0;
        if (s > 0 && c_smooth != 0) {
            const T gsm = (T)(2.0 * c_smooth) * (th - pi * std::tanh(z_s[s - 1]));
            lth_s += gsm;
            lth = -gsm;
        }
        if (gamma != 0) {
            double P, dP;
            power_and_slope(p, speed, P, dP);
            lspeed += (T)(gamma * p.tau * dP);
        }
        g[0] = lth_s * pi * ((T)1 - tz * tz) + (T)(2.0 * p.preact_l2) * zs;
        g[1] = lspeed * (T)p.v_max * sgs * ((T)1 - sgs);
        // the MLP, last layer first; layer k's input is the observation (k = 0) or the
        // stored output of layer k - 1
        int64_t off = hidden_total;
        for (int64_t k = L - 1; k >= 0; --k) {
            const int64_t in = p.dims[k], out = p.dims[k + 1];
            const T* xin;
            if (k == 0) {
                xin = &obs_s[s * S];
            } else {
                off -= in;
                xin = &hid_s[s * hidden_total + off];
            }
            T* dw = dWr[k];
            for (int64_t i = 0; i < in; ++i) {
                const T xv = xin[i];
                if (xv == 0) continue;
                T* row = dw + i * out;
                for (int64_t o = 0; o < out; ++o) row[o] += xv * g[o];
            }
            for (int64_t o = 0; o < out; ++o) dbr[k][o] += g[o];
            affine_t(g.data(), Wr[k], gx.data(), in, out);
            if (k > 0)
                for (int64_t i = 0; i < in; ++i) g[i] = xin[i] > 0 ? gx[i] : (T)0;
            else
                for (int64_t i = 0; i < in; ++i) g[i] = gx[i];
        }
        // the observation [q, users - q, d]
        T gq0 = g[0], gq1 = g[1];
        for (int64_t i = 0; i < N; ++i) { gq0 -= g[2 + 2 * i]; gq1 -= g[3 + 2 * i]; }
        lq[0] += gq0;
        lq[1] += gq1;
        for (int64_t i = 0; i < N; ++i) ld[i] = ldp[i] + g[2 + 2 * N + i];
    }
}

template <typename T>
void run(const Params& p, const T* const* W, const T* const* b, const T* users, const T* start,
         const T* demand, const T* xi, const double* scale, const double* gamma, const double* beta,
         double* terms, double* loss, T* const* dW, T* const* db, int grad) {
    for (int64_t r = 0; r < p.B; ++r)
        run_row<T>(p, r, W, b, users, start, demand, xi, scale[r], gamma[r], beta[r], terms, loss, dW, db,
                   grad != 0);
}

// The policy's heading pre-activation and speed gate at an observation (the forward pass alone).
template <typename T>
inline void policy_head(const Params& p, const T* const* Wr, const T* const* br, const T* obs, T* bufa, T* bufb,
                        T& z, T& sg) {
    const T* x = obs;
    T* y = bufa;
    for (int64_t k = 0; k < p.layers; ++k) {
        affine(x, Wr[k], br[k], y, p.dims[k], p.dims[k + 1]);
        if (k < p.layers - 1)
            for (int64_t o = 0; o < p.dims[k + 1]; ++o) if (y[o] < 0) y[o] = 0;
        x = y;
        y = (y == bufa) ? bufb : bufa;
    }
    z = x[0];
    sg = (T)1 / ((T)1 + std::exp(-x[1]));
}

// The executed mission of a frozen policy, as world.closed_loop_rollout runs it: after its
// completion a scenario hovers (speed 0), is no longer served and its state no longer
// changes, while the policy still acts on its frozen observation; with stop_when_done the
// loop ends once every scenario has finished, and every array is padded with the final
// state (speed 0, no service, the last heading held).  Outputs: positions [B, slots+1, 2],
// backlog [B, slots+1, N], rates [B, slots, N], speed, heading, z [B, slots].
template <typename T>
void execute(const Params& p, const T* const* W, const T* const* b, const T* users_all, const T* start,
             const T* demand, const T* xi_all, int stop_when_done, T* pos, T* backlog, T* rates, T* speed_out,
             T* heading_out, T* z_out) {
    const int64_t N = p.N, L = p.layers, S = p.dims[0], TT = p.slots;
    int64_t width = 0;
    for (int64_t k = 0; k <= L; ++k) if (p.dims[k] > width) width = p.dims[k];
    std::vector<T> obs(S), bufa(width), bufb(width), q(2), d(N);
    std::vector<int64_t> finished(p.B);
    const T pi = (T)M_PI;
    bool all_done = true;
    for (int64_t r = 0; r < p.B; ++r) {
        const T* Wr[MAXL];
        const T* br[MAXL];
        for (int64_t k = 0; k < L; ++k) {
            Wr[k] = W[k] + r * p.dims[k] * p.dims[k + 1];
            br[k] = b[k] + r * p.dims[k + 1];
        }
        const T* users = users_all + r * N * 2;
        const T* xi = xi_all ? xi_all + r * TT * N : nullptr;
        T* P = pos + r * (TT + 1) * 2;
        T* D = backlog + r * (TT + 1) * N;
        T* R = rates + r * TT * N;
        q[0] = start[r * 2]; q[1] = start[r * 2 + 1];
        for (int64_t i = 0; i < N; ++i) d[i] = demand[r * N + i];
        P[0] = q[0]; P[1] = q[1];
        for (int64_t i = 0; i < N; ++i) D[i] = d[i];
        bool done = false, frozen_known = false;
        T zf = 0, thf = 0;
        int64_t tc = TT;
        for (int64_t t = 0; t < TT; ++t) {
            if (!done || !frozen_known) {
                obs[0] = q[0]; obs[1] = q[1];
                for (int64_t i = 0; i < N; ++i) {
                    obs[2 + 2 * i] = users[2 * i] - q[0];
                    obs[3 + 2 * i] = users[2 * i + 1] - q[1];
                    obs[2 + 2 * N + i] = d[i];
                }
            }
            T z, sg;
            if (done) {
                if (!frozen_known) {
                    policy_head(p, Wr, br, obs.data(), bufa.data(), bufb.data(), zf, sg);
                    thf = pi * std::tanh(zf);
                    frozen_known = true;
                }
                z_out[r * TT + t] = zf;
                heading_out[r * TT + t] = thf;
                speed_out[r * TT + t] = 0;
                for (int64_t i = 0; i < N; ++i) R[t * N + i] = 0;
            } else {
                policy_head(p, Wr, br, obs.data(), bufa.data(), bufb.data(), z, sg);
                const T speed = (T)p.v_max * sg;
                const T th = pi * std::tanh(z);
                z_out[r * TT + t] = z;
                heading_out[r * TT + t] = th;
                speed_out[r * TT + t] = speed;
                q[0] = q[0] + speed * std::cos(th);
                q[1] = q[1] + speed * std::sin(th);
                T dsum = 0;
                for (int64_t i = 0; i < N; ++i) {
                    const T rx = users[2 * i] - q[0], ry = users[2 * i + 1] - q[1];
                    T dist2 = rx * rx + ry * ry;
                    if (dist2 < (T)p.delta) dist2 = (T)p.delta;
                    const T path = p.half_nu == 1.0 ? dist2 : std::pow(dist2, (T)p.half_nu);
                    T snr = (T)p.eta / ((T)p.sigma2 * path);
                    if (xi) snr *= xi[t * N + i];
                    const T rate = std::log1p(snr);
                    R[t * N + i] = rate;
                    const T dn = d[i] - (T)p.tau * rate;
                    d[i] = dn > 0 ? dn : (T)0;
                    dsum += d[i];
                }
                if ((double)dsum < p.thr) { done = true; tc = t + 1; }
            }
            P[(t + 1) * 2] = q[0]; P[(t + 1) * 2 + 1] = q[1];
            for (int64_t i = 0; i < N; ++i) D[(t + 1) * N + i] = d[i];
        }
        finished[r] = tc;
        if (!done) all_done = false;
    }
    if (stop_when_done && all_done && p.B > 0) {   // the loop ended at the last completion: padded
        int64_t end = 0;
        for (int64_t r = 0; r < p.B; ++r) if (finished[r] > end) end = finished[r];
        for (int64_t r = 0; r < p.B; ++r)
            for (int64_t t = end; t < TT; ++t) {
                heading_out[r * TT + t] = heading_out[r * TT + end - 1];
                z_out[r * TT + t] = z_out[r * TT + end - 1];
            }
    }
}

}  // namespace

extern "C" {

// consts: v_max, tau, delta, sigma2, eta, area, thr, half_nu, pp, c_v, preact_l2,
//         P0, Pi, U_tip, v0, d0, rho, s, A
#define L4V_PARAMS(B, N, slots, layers, dims, c)                                               \
    Params p{B, N, slots, layers, dims, c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8], c[9], \
             c[10], c[11], c[12], c[13], c[14], c[15], c[16], c[17], c[18]}

int l4v_rollout_f32(int64_t B, int64_t N, int64_t slots, int64_t layers, const int64_t* dims,
                    const double* c, const float* const* W, const float* const* b, const float* users,
                    const float* start, const float* demand, const float* xi, const double* scale,
                    const double* gamma, const double* beta, double* terms, double* loss,
                    float* const* dW, float* const* db, int grad) {
    if (layers > MAXL) return 1;
    L4V_PARAMS(B, N, slots, layers, dims, c);
    run<float>(p, W, b, users, start, demand, xi, scale, gamma, beta, terms, loss, dW, db, grad);
    return 0;
}

int l4v_rollout_f64(int64_t B, int64_t N, int64_t slots, int64_t layers, const int64_t* dims,
                    const double* c, const double* const* W, const double* const* b, const double* users,
                    const double* start, const double* demand, const double* xi, const double* scale,
                    const double* gamma, const double* beta, double* terms, double* loss,
                    double* const* dW, double* const* db, int grad) {
    if (layers > MAXL) return 1;
    L4V_PARAMS(B, N, slots, layers, dims, c);
    run<double>(p, W, b, users, start, demand, xi, scale, gamma, beta, terms, loss, dW, db, grad);
    return 0;
}


#define L4V_EXECUTE(NAME, T)                                                                                \
    int NAME(int64_t B, int64_t N, int64_t slots, int64_t layers, const int64_t* dims, const double* c,     \
             const T* const* W, const T* const* b, const T* users, const T* start, const T* demand,        \
             const T* xi, int stop_when_done, T* pos, T* backlog, T* rates, T* speed, T* heading, T* z) { \
        if (layers > MAXL) return 1;                                                                      \
        L4V_PARAMS(B, N, slots, layers, dims, c);                                                         \
        execute<T>(p, W, b, users, start, demand, xi, stop_when_done, pos, backlog, rates, speed, heading, z); \
        return 0;                                                                                         \
    }
L4V_EXECUTE(l4v_execute_f32, float)
L4V_EXECUTE(l4v_execute_f64, double)

}
