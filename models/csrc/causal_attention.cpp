// A libtorch autograd op for causal self-attention on CPU whose per-head forward and backward
// are Rust functions (models/src/iie/causal_attention.rs), passed in as function pointers so
// that this file needs no Rust symbols at link time.
//
// Why: see the header of causal_attention.rs (libtorch's CPU flash kernel spends most of the
// GPT's training step in tiny-head-dim GEMM calls).

#include <ATen/Parallel.h>
#include <torch/csrc/autograd/custom_function.h>

#include <cstdint>
#include <cstring>
#include <exception>

namespace {

using ForwardHead = void (*)(const float* q, const float* k, const float* v, float* o,
                             float* lse, int64_t len, int64_t head_dim, float scale);
using BackwardHead = void (*)(const float* q, const float* k, const float* v, const float* o,
                              const float* lse, const float* grad_o, float* grad_q,
                              float* grad_k, float* grad_v, int64_t len, int64_t head_dim,
                              float scale);

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

struct CausalAttention : public torch::autograd::Function<CausalAttention> {
  // q, k, v: [B, H, L, hd] float32 on CPU (any strides).
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& q_in, const at::Tensor& k_in,
                            const at::Tensor& v_in, double scale, int64_t forward_head,
                            int64_t backward_head) {
    auto q = q_in.contiguous();
    auto k = k_in.contiguous();
    auto v = v_in.contiguous();
    const auto sizes = q.sizes();
    const int64_t heads = sizes[0] * sizes[1], len = sizes[2], hd = sizes[3];
    auto o = at::empty_like(q);
    auto lse = at::empty({sizes[0], sizes[1], len}, q.options());
    auto fwd = reinterpret_cast<ForwardHead>(forward_head);
    const float *qp = q.data_ptr<float>(), *kp = k.data_ptr<float>(), *vp = v.data_ptr<float>();
    float *op = o.data_ptr<float>(), *lp = lse.data_ptr<float>();
    const float s = static_cast<float>(scale);
    at::parallel_for(0, heads, 1, [&](int64_t begin, int64_t end) {
      for (int64_t h = begin; h < end; ++h) {
        const int64_t off = h * len * hd;
        fwd(qp + off, kp + off, vp + off, op + off, lp + h * len, len, hd, s);
      }
    });
    ctx->save_for_backward({q, k, v, o, lse});
    ctx->saved_data["scale"] = scale;
    ctx->saved_data["backward_head"] = backward_head;
    return o;
  }

  static variable_list backward(AutogradContext* ctx, variable_list grads) {
    auto saved = ctx->get_saved_variables();
    const auto &q = saved[0], &k = saved[1], &v = saved[2], &o = saved[3], &lse = saved[4];
    auto grad_o = grads[0].contiguous();
    const float s = static_cast<float>(ctx->saved_data["scale"].toDouble());
    auto bwd = reinterpret_cast<BackwardHead>(ctx->saved_data["backward_head"].toInt());
    const auto sizes = q.sizes();
    const int64_t heads = sizes[0] * sizes[1], len = sizes[2], hd = sizes[3];
    auto gq = at::empty_like(q), gk = at::empty_like(k), gv = at::empty_like(v);
    const float *qp = q.data_ptr<float>(), *kp = k.data_ptr<float>(), *vp = v.data_ptr<float>();
    const float *op = o.data_ptr<float>(), *lp = lse.data_ptr<float>();
    const float* gop = grad_o.data_ptr<float>();
    float *gqp = gq.data_ptr<float>(), *gkp = gk.data_ptr<float>(), *gvp = gv.data_ptr<float>();
    at::parallel_for(0, heads, 1, [&](int64_t begin, int64_t end) {
      for (int64_t h = begin; h < end; ++h) {
        const int64_t off = h * len * hd;
        bwd(qp + off, kp + off, vp + off, op + off, lp + h * len, gop + off, gqp + off,
            gkp + off, gvp + off, len, hd, s);
      }
    });
    return {gq, gk, gv, at::Tensor(), at::Tensor(), at::Tensor()};
  }
};

char* copy_message(const char* what) {
  const size_t n = std::strlen(what) + 1;
  char* out = static_cast<char*>(std::malloc(n));
  if (out != nullptr) {
    std::memcpy(out, what, n);
  }
  return out;
}

}  // namespace

// Returns a new tensor (owned by the caller, as tch's `Tensor::from_ptr` expects), or null with
// `*error` set to a malloc'ed message (free it with `iie_causal_attention_free_error`).
extern "C" at::Tensor* iie_causal_attention(const at::Tensor* q, const at::Tensor* k,
                                            const at::Tensor* v, double scale,
                                            ForwardHead forward_head,
                                            BackwardHead backward_head, char** error) {
  try {
    *error = nullptr;
    return new at::Tensor(CausalAttention::apply(*q, *k, *v, scale,
                                                 reinterpret_cast<int64_t>(forward_head),
                                                 reinterpret_cast<int64_t>(backward_head)));
  } catch (const std::exception& e) {
    *error = copy_message(e.what());
  } catch (...) {
    *error = copy_message("unknown C++ exception");
  }
  return nullptr;
}

extern "C" void iie_causal_attention_free_error(char* error) { std::free(error); }
