// Makes a bfloat16 copy of a frozen TorchScript model (tools/bf16_models.sh builds and runs it).
//
//   bf16_torchscript IN.pt OUT.pt float|int32 D0 D1 D2 D3
//
// Loads the frozen f32 module IN.pt, rewrites its `forward` graph so that the convolutions and the
// cheap layers between them run in bfloat16, saves OUT.pt, reloads it and runs both on three seeded
// inputs of shape [D0, D1, D2, D3] (float: uniform in [-2, 2]; int32: integers in [0, 255]),
// printing the time of each and the largest and mean absolute differences of their outputs. The
// inputs and outputs keep their types (the new graph casts), so a caller swaps the files and
// nothing else. Exits 1 on any error, or when the graph has no convolution to convert.
//
// The rewrite (`bf16_region`), in graph order:
// - every `aten::_convolution` takes its weight and bias as bf16 constants and its input in bf16
//   (a cast is inserted unless the input is bf16 already); its output is bf16;
// - a layer of `KEEP_BF16` (activations, adds, pads, pools, the bilinear upsampling, concatenation,
//   reshapes and splits) whose tensor inputs are all bf16 stays bf16;
// - any other use of a bf16 value gets it cast back to f32 first (one cast per value): the
//   networks' heads (sigmoids, MoveNet's decoding with its argmax, indices and coordinates) and
//   anything mixing a bf16 value with an f32 one run in f32 as before.
//
// Why: on a CPU with native bf16 arithmetic (AVX512-BF16: AMD Zen 4, Intel Cooper Lake and later)
// oneDNN's bf16 convolutions run about twice as fast as f32 (NanoDet's 416 × 1248 three-view strip
// 71 → 45 ms, a MoveNet pass 25 → 12 ms on 2 cores; README, "The whole command against its floor").
// Without it oneDNN emulates bf16 and is slower than f32, so the program chooses per machine
// (`detect::Precision`). Accumulation stays f32 inside oneDNN; the inputs and weights are rounded
// to bf16's 8-bit mantissa.
#include <torch/csrc/jit/ir/constants.h>
#include <torch/csrc/jit/ir/ir.h>
#include <torch/csrc/jit/passes/dead_code_elimination.h>
#include <torch/script.h>

#include "torchscript_tool.h"

#include <chrono>
#include <cstdlib>
#include <iostream>
#include <set>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <vector>

namespace {

using namespace torch::jit;

// Layers that stay in bf16 when every tensor input is bf16: elementwise activations and sums,
// padding, pooling, resampling and the layout operations between convolutions.
const std::set<std::string> KEEP_BF16 = {
    "aten::add",      "aten::add_",       "aten::relu",       "aten::relu_",
    "aten::hardtanh", "aten::hardtanh_",  "aten::leaky_relu", "aten::max_pool2d",
    "aten::upsample_bilinear2d",          "aten::cat",        "aten::pad",
    "aten::constant_pad_nd",              "aten::reshape",    "aten::permute",
    "aten::contiguous",                   "aten::split",      "aten::split_with_sizes",
    "aten::slice",    "aten::transpose",  "prim::ListConstruct", "prim::ListUnpack"};

// `aten::to(v, dtype)` inserted at the graph's insertion point.
Value* insert_cast(Graph& g, Value* v, c10::ScalarType t) {
  Value* dtype = g.insertConstant(IValue(static_cast<int64_t>(t)));
  Value* no = g.insertConstant(IValue(false));
  Value* none = g.insertConstant(IValue());
  Node* n = g.create(aten::to, {v, dtype, no, no, none});
  g.insertNode(n);
  n->output()->setType(TensorType::get());
  return n->output();
}

bool is_f32_constant(Value* v) {
  auto iv = toIValue(v);
  return iv && iv->isTensor() && iv->toTensor().scalar_type() == torch::kFloat;
}

// A tensor, or a list of tensors.
bool holds_tensors(Value* v) {
  const auto k = v->type()->kind();
  if (k == c10::TypeKind::TensorType) return true;
  if (k != c10::TypeKind::ListType) return false;
  return v->type()->castRaw<c10::ListType>()->getElementType()->kind() ==
         c10::TypeKind::TensorType;
}

struct Rewritten {
  int convolutions = 0;
  int casts = 0;
};

Rewritten bf16_region(Module& module) {
  auto graph = module.get_method("forward").graph();
  Rewritten r;
  std::unordered_set<Value*> bf16;
  std::unordered_map<Value*, Value*> as_f32;  // one f32 copy per bf16 value
  std::vector<Node*> nodes(graph->nodes().begin(), graph->nodes().end());
  for (Node* n : nodes) {
    if (n->kind() == aten::_convolution) {
      WithInsertPoint guard(n);
      for (size_t i = 1; i <= 2; ++i) {  // (input, weight, bias, …)
        if (is_f32_constant(n->input(i))) {
          auto t = toIValue(n->input(i))->toTensor().to(torch::kBFloat16);
          n->replaceInput(i, graph->insertConstant(IValue(t)));
        }
      }
      if (!bf16.count(n->input(0))) {
        n->replaceInput(0, insert_cast(*graph, n->input(0), torch::kBFloat16));
        ++r.casts;
      }
      bf16.insert(n->output());
      ++r.convolutions;
      continue;
    }
    bool any = false, all = true;
    for (Value* v : n->inputs()) {
      if (!holds_tensors(v)) continue;
      if (bf16.count(v)) any = true;
      else all = false;
    }
    if (!any) continue;
    if (all && KEEP_BF16.count(n->kind().toQualString())) {
      for (Value* o : n->outputs())
        if (holds_tensors(o)) bf16.insert(o);
      continue;
    }
    for (size_t i = 0; i < n->inputs().size(); ++i) {
      Value* v = n->input(i);
      if (!bf16.count(v)) continue;
      if (v->type()->kind() != c10::TypeKind::TensorType)
        throw std::runtime_error(std::string("a list of bf16 tensors reaches ") +
                                 n->kind().toQualString());
      auto it = as_f32.find(v);
      if (it == as_f32.end()) {
        WithInsertPoint guard(v->node()->next());
        it = as_f32.emplace(v, insert_cast(*graph, v, torch::kFloat)).first;
        ++r.casts;
      }
      n->replaceInput(i, it->second);
    }
  }
  for (size_t i = 0; i < graph->outputs().size(); ++i)
    if (bf16.count(graph->outputs()[i]))
      throw std::runtime_error("a bf16 tensor is a graph output");
  EliminateDeadCode(graph);
  return r;
}

double run_ms(Module& m, const torch::Tensor& x, c10::IValue& out) {
  const auto t0 = std::chrono::steady_clock::now();
  out = m.forward({x});
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

int main(int argc, char** argv) {
  const auto args = tool::parse_args("bf16_torchscript", argc, argv);
  if (!args) return 2;
  const std::string& in = args->in;
  const std::string& out = args->out;
  try {
    torch::NoGradGuard no_grad;
    torch::jit::setGraphExecutorOptimize(false);  // as svm-insert runs them
    auto f32 = torch::jit::load(in);
    f32.eval();
    auto converted = torch::jit::load(in);
    converted.eval();
    const Rewritten r = bf16_region(converted);
    if (r.convolutions == 0) {
      std::cerr << "bf16_torchscript: " << in << " has no convolution to convert\n";
      return 1;
    }
    converted.save(out);
    auto bf16 = torch::jit::load(out);
    std::cout << out << ": " << r.convolutions << " convolutions in bf16, " << r.casts
              << " casts\n";
    tool::Differences d;
    double ms_f32 = 0.0, ms_bf16 = 0.0;
    for (int seed = 0; seed < 3; ++seed) {
      const auto x = tool::seeded_input(*args, seed);
      c10::IValue a, b;
      const double ta = run_ms(f32, x, a), tb = run_ms(bf16, x, b);
      if (seed > 0) {  // the first call creates oneDNN's kernels
        ms_f32 += ta / 2.0;
        ms_bf16 += tb / 2.0;
      }
      tool::add_differences(a, b, d);
    }
    std::cout << out << ": |bf16 - f32| largest " << d.worst << ", mean " << d.mean()
              << " on 3 seeded inputs; " << ms_f32 << " ms f32, " << ms_bf16 << " ms bf16\n";
  } catch (const std::exception& e) {
    std::cerr << "bf16_torchscript: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
