#include "ipress/optim/ema.h"

#include <algorithm>
#include <cmath>
#include <functional>

#include "ipress/base/error.h"
#include "ipress/base/threads.h"
#include "ipress/nn/norm.h"

namespace ipress::optim {

EmaModel::EmaModel(nn::Module& averaged, const EmaOptions& options) : averaged_(averaged), options_(options) {
  if (!(options.inv_gamma > 0.0) || !(options.power > 0.0) || options.min_value > options.max_value)
    throw Error("EmaModel: need inv_gamma > 0, power > 0 and min_value <= max_value");
}

double EmaModel::decay(int64_t updates_done) const {
  const int64_t n = std::max<int64_t>(0, updates_done - options_.update_after_step - 1);
  if (n <= 0) return 0.0;
  const double value = 1.0 - std::pow(1.0 + double(n) / options_.inv_gamma, -options_.power);
  return std::clamp(value, options_.min_value, options_.max_value);
}

void EmaModel::step(const nn::Module& model) {
  const double d = decay(optimization_step_);
  const float df = float(d), one_minus = float(1.0 - d);
  auto copy_values = [](Tensor& dst, const Tensor& src) {
    std::copy(src.data(), src.data() + src.numel(), dst.data());
  };
  // Walk both module trees in parallel, one module at a time (like DP's zip over modules()).
  std::function<void(nn::Module&, const nn::Module&, const std::string&)> visit =
      [&](nn::Module& ema, const nn::Module& src, const std::string& prefix) {
        const bool is_bn = dynamic_cast<const nn::BatchNorm2d*>(&src) != nullptr;
        auto own = [](const nn::NamedTensors& all) {
          nn::NamedTensors out;
          for (const auto& kv : all)
            if (kv.first.find('.') == std::string::npos) out.push_back(kv);
          return out;
        };
        const nn::NamedTensors ep = own(ema.named_parameters()), sp = own(src.named_parameters());
        const nn::NamedTensors eb = own(ema.named_buffers()), sb = own(src.named_buffers());
        const auto ec = ema.named_children(), sc = src.named_children();
        if (ep.size() != sp.size() || eb.size() != sb.size() || ec.size() != sc.size())
          throw Error("EmaModel: averaged model and model differ in structure at '" + prefix + "'");
        for (size_t i = 0; i < ep.size(); ++i) {
          Tensor dst = ep[i].second;
          const Tensor& s = sp[i].second;
          if (ep[i].first != sp[i].first || dst.shape() != s.shape())
            throw Error("EmaModel: parameter '" + prefix + ep[i].first + "' " + dst.shape().str() +
                        " does not match model's '" + prefix + sp[i].first + "' " + s.shape().str());
          if (is_bn || !s.requires_grad()) {
            copy_values(dst, s);
          } else {
            float* e = dst.data();
            const float* p = s.data();
            const int64_t n = dst.numel();
#pragma omp parallel for schedule(static) num_threads(num_threads()) if (n >= (int64_t(1) << 16))
            for (int64_t j = 0; j < n; ++j) e[j] = e[j] * df + p[j] * one_minus;
          }
        }
        if (options_.copy_buffers)
          for (size_t i = 0; i < eb.size(); ++i) {
            Tensor dst = eb[i].second;
            if (dst.shape() != sb[i].second.shape())
              throw Error("EmaModel: buffer '" + prefix + eb[i].first + "' shapes differ");
            copy_values(dst, sb[i].second);
          }
        for (size_t i = 0; i < ec.size(); ++i) {
          if (ec[i].first != sc[i].first)
            throw Error("EmaModel: child '" + prefix + ec[i].first + "' does not match '" + prefix + sc[i].first + "'");
          visit(*ec[i].second, *sc[i].second, prefix + ec[i].first + ".");
        }
      };
  visit(averaged_, model, "");
  last_decay_ = d;
  ++optimization_step_;
}

}  // namespace ipress::optim
