// Freezes a traced TorchScript module for fast loading (tools/freeze_models.sh builds and runs it).
//
//   freeze_torchscript IN.pt OUT.pt float|int32 D0 D1 D2 D3
//
// Loads IN.pt, upcasts its parameters to f32, freezes it (`torch::jit::freeze`: parameters and
// attributes become constants of one inlined `forward` graph, submodules and their per-class code
// are gone, the frozen-graph optimisations fold what they can), folds its explicit zero pads into
// the convolutions (below), saves OUT.pt, reloads it and runs both modules on three seeded inputs
// of shape [D0, D1, D2, D3] (float: uniform in [-2, 2]; int32: integers in [0, 255], an RGB photo)
// and prints the largest absolute difference of their outputs. Exits 1 on a difference above 1e-3
// or any error. A module without parameters (frozen already, or a trace whose weights are
// constants) is frozen again and its pads folded; one whose graph comes out the same is left
// alone (exit 0, nothing written), so that the script is idempotent.
//
// Pads: onnx2torch writes an ONNX convolution's padding as an `aten::pad` before an unpadded
// convolution (NanoDet: 29 of them, one before every 3×3 convolution and the max pool), and the
// traced TFJS segmentation network has an `aten::constant_pad_nd` before most of its convolutions
// (16 of its 28 pad nothing); each copies the whole activation into a new tensor. A constant pad that is symmetric in H
// and in W, whose only user is a convolution without padding (value 0) or a max pool without
// padding (value −inf), is that operator's own padding: the pad goes and the operator pads.
// MoveNet's pads, and 4 of the segmentation network's, are asymmetric (TensorFlow's SAME for
// stride 2) and stay.
//
// Why: the models converted by onnx2torch are traced modules of hundreds of submodules, each with
// its own TorchScript class whose code libtorch compiles on every load (MoveNet: 734 code files,
// 1.1 MB), and the graph executor runs each submodule's method as a call. Frozen, MoveNet loads in
// ~45 instead of ~130 ms (README, "Detection").
#include <torch/csrc/jit/ir/constants.h>
#include <torch/csrc/jit/ir/ir.h>
#include <torch/csrc/jit/passes/dead_code_elimination.h>
#include <torch/csrc/jit/passes/freeze_module.h>
#include <torch/script.h>

#include "torchscript_tool.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <optional>
#include <sstream>
#include <iostream>
#include <string>
#include <vector>

namespace {

// The integers of a constant int list (a constant, or a list construct of constants).
std::optional<std::vector<int64_t>> constant_ints(torch::jit::Value* v) {
  if (auto iv = torch::jit::toIValue(v)) {
    if (iv->isIntList()) return iv->toIntVector();
    return std::nullopt;
  }
  torch::jit::Node* n = v->node();
  if (n->kind() != torch::jit::prim::ListConstruct) return std::nullopt;
  std::vector<int64_t> out;
  for (torch::jit::Value* i : n->inputs()) {
    auto iv = torch::jit::toIValue(i);
    if (!iv || !iv->isInt()) return std::nullopt;
    out.push_back(iv->toInt());
  }
  return out;
}

// Folds the foldable `aten::pad`s of the module's forward graph (see the top); returns how many.
int fold_pads(torch::jit::Module& module) {
  using namespace torch::jit;
  auto graph = module.get_method("forward").graph();
  int folded = 0;
  // A pad of zeros is a copy: folded the same way (the operator's padding stays 0).
  for (auto it = graph->nodes().begin(); it != graph->nodes().end();) {
    Node* pad = *it;
    ++it;
    // aten::pad(input, pad = [W left, W right, H top, H bottom, C…, N…], mode, value), or
    // aten::constant_pad_nd(input, pad, value) (the traced segmentation network's).
    std::optional<c10::IValue> value;
    if (pad->kind() == aten::pad) {
      auto mode = toIValue(pad->input(2));
      if (!mode || !mode->isString() || mode->toStringRef() != "constant") continue;
      value = toIValue(pad->input(3));
    } else if (pad->kind() == aten::constant_pad_nd) {
      value = toIValue(pad->input(2));
    } else {
      continue;
    }
    auto p = constant_ints(pad->input(1));
    if (!p || !value || !(value->isDouble() || value->isInt())) continue;
    const auto& q = *p;
    if (q.size() < 4 || q[0] != q[1] || q[2] != q[3]) continue;
    bool inner = true;
    for (size_t i = 4; i < q.size(); ++i) inner = inner && q[i] == 0;
    if (!inner || pad->output()->uses().size() != 1) continue;
    const Use use = pad->output()->uses()[0];
    Node* op = use.user;
    if (use.offset != 0) continue;
    const double v = value->isDouble() ? value->toDouble() : double(value->toInt());
    size_t padding_input;
    if (op->kind() == aten::_convolution && v == 0.0) {
      padding_input = 4;  // (input, weight, bias, stride, padding, …)
    } else if (op->kind() == aten::max_pool2d && std::isinf(v) && v < 0.0) {
      padding_input = 3;  // (input, kernel_size, stride, padding, …)
    } else {
      continue;
    }
    auto current = constant_ints(op->input(padding_input));
    if (!current || current->size() != 2 || (*current)[0] != 0 || (*current)[1] != 0) continue;
    WithInsertPoint guard(op);
    Value* padding = graph->insertConstant(IValue(std::vector<int64_t>{q[2], q[0]}));
    op->replaceInput(padding_input, padding);
    op->replaceInput(0, pad->input(0));
    pad->destroy();
    ++folded;
  }
  EliminateDeadCode(graph);
  return folded;
}

// The forward graph as text, without its first line (the module's mangled class name, which
// every load and freeze renumbers) and without the source comments (`# file:line`).
std::string graph_text(torch::jit::Module& module) {
  std::ostringstream os;
  os << *module.get_method("forward").graph();
  std::istringstream lines(os.str());
  std::string line, out;
  std::getline(lines, line);
  while (std::getline(lines, line)) {
    out += line.substr(0, line.find(" # ")) + "\n";
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  const auto args = tool::parse_args("freeze_torchscript", argc, argv);
  if (!args) return 2;
  const std::string& in = args->in;
  const std::string& out = args->out;
  try {
    torch::NoGradGuard no_grad;
    auto original = torch::jit::load(in);
    torch::jit::Module frozen;
    bool refrozen = false;
    if (original.parameters().size() == 0) {
      // Frozen already, or a trace whose weights are constants (the segmentation network's):
      // frozen again, constant work (the traced weights' layout changes) folds away; a module
      // that comes out the same is left alone.
      auto again = torch::jit::load(in);
      again.eval();
      frozen = torch::jit::freeze(again);
      refrozen = true;
      std::cout << in << ": frozen again; " << fold_pads(frozen) << " pads folded\n";
    } else {
      original.to(torch::kFloat);
      original.eval();
      frozen = torch::jit::freeze(original);
      std::cout << in << ": " << fold_pads(frozen) << " pads folded\n";
    }
    frozen.save(out);
    auto reloaded = torch::jit::load(out);
    // Compared as saved and reloaded (a reload renumbers the graph's values).
    if (refrozen && graph_text(reloaded) == graph_text(original)) {
      std::remove(out.c_str());
      std::cout << in << ": the same graph; left as it is\n";
      return 0;
    }
    tool::Differences d;
    for (int seed = 0; seed < 3; ++seed) {
      const auto x = tool::seeded_input(*args, seed);
      tool::add_differences(original.forward({x}), reloaded.forward({x}), d);
    }
    const double worst = d.worst;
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
