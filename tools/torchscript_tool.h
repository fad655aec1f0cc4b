// What the model tools (tools/freeze_torchscript.cpp, tools/bf16_torchscript.cpp) share: their
// command line `TOOL IN.pt OUT.pt float|int32 D0 D1 D2 D3`, the seeded inputs they run a model on,
// and the comparison of two models' outputs.
#pragma once

#include <torch/script.h>

#include <algorithm>
#include <cstdlib>
#include <iostream>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace tool {

// The tools' arguments: the model in, the model out, the input's kind and shape.
struct Args {
  std::string in, out, kind;
  std::vector<int64_t> shape;
};

// Parses `IN.pt OUT.pt float|int32 D0 D1 D2 D3`; prints a one-line usage or error naming the tool
// and returns nothing when the arguments are wrong.
inline std::optional<Args> parse_args(const std::string& tool, int argc, char** argv) {
  if (argc != 8) {
    std::cerr << "usage: " << tool << " IN.pt OUT.pt float|int32 D0 D1 D2 D3\n";
    return std::nullopt;
  }
  Args a{argv[1], argv[2], argv[3], {}};
  if (a.kind != "float" && a.kind != "int32") {
    std::cerr << tool << ": input kind must be float or int32, not " << a.kind << "\n";
    return std::nullopt;
  }
  for (int i = 4; i < 8; ++i) {
    const long long d = std::atoll(argv[i]);
    if (d <= 0) {
      std::cerr << tool << ": dimension " << i - 3 << " must be a positive integer, not "
                << argv[i] << "\n";
      return std::nullopt;
    }
    a.shape.push_back(d);
  }
  return a;
}

// The seeded input number `seed` of the given kind and shape: float uniform in [-2, 2], or int32
// integers in [0, 255] (an RGB photo).
inline torch::Tensor seeded_input(const Args& a, int seed) {
  torch::manual_seed(seed);
  return a.kind == "float" ? torch::rand(a.shape) * 4.0 - 2.0
                           : torch::randint(0, 256, a.shape, torch::kInt);
}

// Absolute differences between two outputs, accumulated over their tensors.
struct Differences {
  double worst = 0.0, sum = 0.0, count = 0.0;
  double mean() const { return count > 0.0 ? sum / count : 0.0; }
};

// Adds the differences of two outputs (tensors, or tuples or lists of them) of the same shapes
// and types to `d`; throws when their structure, shapes or types differ.
inline void add_differences(const c10::IValue& a, const c10::IValue& b, Differences& d) {
  if (a.isTensor() && b.isTensor()) {
    if (a.toTensor().scalar_type() != b.toTensor().scalar_type())
      throw std::runtime_error("output types differ");
    auto x = a.toTensor().to(torch::kDouble);
    auto y = b.toTensor().to(torch::kDouble);
    if (x.sizes() != y.sizes()) throw std::runtime_error("output shapes differ");
    if (x.numel() == 0) return;
    auto diff = (x - y).abs();
    d.worst = std::max(d.worst, diff.max().item<double>());
    d.sum += diff.sum().item<double>();
    d.count += double(diff.numel());
    return;
  }
  if ((a.isTuple() && b.isTuple()) || (a.isList() && b.isList())) {
    const auto xs = a.isTuple() ? a.toTupleRef().elements().vec() : a.toListRef().vec();
    const auto ys = b.isTuple() ? b.toTupleRef().elements().vec() : b.toListRef().vec();
    if (xs.size() != ys.size()) throw std::runtime_error("outputs differ in length");
    for (size_t i = 0; i < xs.size(); ++i) add_differences(xs[i], ys[i], d);
    return;
  }
  throw std::runtime_error("unsupported output type " + a.tagKind());
}

}  // namespace tool
