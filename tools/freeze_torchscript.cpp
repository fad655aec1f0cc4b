// Freezes a traced TorchScript module for fast loading (tools/freeze_models.sh builds and runs it).
//
//   freeze_torchscript IN.pt OUT.pt float|int32 D0 D1 D2 D3
//
// Loads IN.pt, upcasts its parameters to f32, freezes it (`torch::jit::freeze`: parameters and
// attributes become constants of one inlined `forward` graph, submodules and their per-class code
// are gone, the frozen-graph optimisations fold what they can), saves OUT.pt, reloads it and runs
// both modules on three seeded inputs of shape [D0, D1, D2, D3] (float: uniform in [-2, 2];
// int32: integers in [0, 255], an RGB photo) and prints the largest absolute difference of their
// outputs. Exits 1 on a difference above 1e-3 or any error. A module without parameters is taken
// for frozen already and left alone (exit 0, nothing written), so that the script is idempotent.
//
// Why: the models converted by onnx2torch are traced modules of hundreds of submodules, each with
// its own TorchScript class whose code libtorch compiles on every load (MoveNet: 734 code files,
// 1.1 MB), and the graph executor runs each submodule's method as a call. Frozen, MoveNet loads in
// ~45 instead of ~130 ms (README, "Detection").
#include <torch/csrc/jit/passes/freeze_module.h>
#include <torch/script.h>

#include <cstdlib>
#include <iostream>
#include <string>
#include <vector>

namespace {

// Largest absolute difference between two outputs (tensors, or tuples/lists of them).
double max_diff(const c10::IValue& a, const c10::IValue& b) {
  if (a.isTensor() && b.isTensor()) {
    auto x = a.toTensor().to(torch::kDouble);
    auto y = b.toTensor().to(torch::kDouble);
    if (x.sizes() != y.sizes()) throw std::runtime_error("output shapes differ");
    return x.numel() == 0 ? 0.0 : (x - y).abs().max().item<double>();
  }
  if (a.isTuple() && b.isTuple()) {
    const auto& xs = a.toTupleRef().elements();
    const auto& ys = b.toTupleRef().elements();
    if (xs.size() != ys.size()) throw std::runtime_error("output tuples differ in length");
    double d = 0.0;
    for (size_t i = 0; i < xs.size(); ++i) d = std::max(d, max_diff(xs[i], ys[i]));
    return d;
  }
  if (a.isList() && b.isList()) {
    auto xs = a.toListRef();
    auto ys = b.toListRef();
    if (xs.size() != ys.size()) throw std::runtime_error("output lists differ in length");
    double d = 0.0;
    for (size_t i = 0; i < xs.size(); ++i) d = std::max(d, max_diff(xs[i], ys[i]));
    return d;
  }
  throw std::runtime_error("unsupported output type " + a.tagKind());
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 8) {
    std::cerr << "usage: freeze_torchscript IN.pt OUT.pt float|int32 D0 D1 D2 D3\n";
    return 2;
  }
  const std::string in = argv[1], out = argv[2], kind = argv[3];
  if (kind != "float" && kind != "int32") {
    std::cerr << "freeze_torchscript: input kind must be float or int32, not " << kind << "\n";
    return 2;
  }
  std::vector<int64_t> shape;
  for (int i = 4; i < 8; ++i) shape.push_back(std::atoll(argv[i]));
  try {
    torch::NoGradGuard no_grad;
    auto original = torch::jit::load(in);
    if (original.parameters().size() == 0) {
      std::cout << in << ": has no parameters (frozen already); left as it is\n";
      return 0;
    }
    original.to(torch::kFloat);
    original.eval();
    auto frozen = torch::jit::freeze(original);
    frozen.save(out);
    auto reloaded = torch::jit::load(out);
    double worst = 0.0;
    for (int seed = 0; seed < 3; ++seed) {
      torch::manual_seed(seed);
      auto x = kind == "float" ? torch::rand(shape) * 4.0 - 2.0
                               : torch::randint(0, 256, shape, torch::kInt);
      auto a = original.forward({x});
      auto b = reloaded.forward({x});
      worst = std::max(worst, max_diff(a, b));
    }
    std::cout << out << ": frozen; largest |frozen - original| on 3 seeded inputs: " << worst
              << "\n";
    if (!(worst <= 1e-3)) {
      std::cerr << "freeze_torchscript: the frozen module differs from the original by " << worst
                << "\n";
      return 1;
    }
  } catch (const std::exception& e) {
    std::cerr << "freeze_torchscript: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
