"""The stage-1 network (paper section IV-A): VGG-16 made fully convolutional, with a class branch
(softmax over K object classes + background) and a class-agnostic aspect-ratio branch off the conv2
block (softmax over 7 aspect-ratio bins).

Geometry (every pooling is 2x2 stride 2, floor; every 3x3 conv keeps the size):
- The class branch is VGG-16's conv1..conv5 (13 convs, 5 pools, stride 32), then fc6 as a k x k
  convolution with k = input_size / 32 (7 for 224) without padding, fc7 and the classifier as 1x1
  convolutions. A 224 x 224 input gives one output cell; an H x W input gives
  (floor(H/32) - k + 1) x (floor(W/32) - k + 1) cells. Cell (i, j) sees the input window
  [32 j, 32 j + input_size) x [32 i, 32 i + input_size) (x, y), which is what it was trained on.
- The aspect branch starts at the output of the conv2 block (after pool2, stride 4), runs two
  3x3 convs each followed by a pool and a third pool (stride 32), then the same k x k and 1x1
  convolutions, so its grid equals the class grid cell for cell.
- BatchNorm follows each 3x3 conv (VGG-16 has none; without it a 16-layer net trained from scratch
  in minutes on a CPU does not converge). It is folded into the convolutions at ONNX export.
- Input: RGB, float32, 0..255, NCHW; normalisation is inside the graph. Outputs: class
  probabilities (N, K+1, h, w) with channel 0 = background, aspect probabilities (N, 7, h, w).
- Width multiplier `width` scales every channel count (VGG-16's 64..512 and fc6/fc7's 4096);
  width = 1.0 is the full VGG-16.
"""
import math

import torch
import torch.nn as nn

VGG16 = [64, 64, "M", 128, 128, "M", 256, 256, 256, "M", 512, 512, 512, "M", 512, 512, 512, "M"]
STRIDE = 32

# Aspect-ratio bins of r = w / h of the object's visible box: centres log2 r = -1.5 .. 1.5 in steps
# of 0.5 (r = 0.354, 0.5, 0.707, 1, 1.414, 2, 2.828); a box falls in the bin of the nearest centre
# in log2 r (edges at log2 r = +-0.25, +-0.75, +-1.25; the outer bins are open).
ASPECT_LOG2_CENTRES = [-1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5]


def aspect_bin(w, h):
    r = math.log2(w / h)
    return min(range(len(ASPECT_LOG2_CENTRES)), key=lambda k: abs(ASPECT_LOG2_CENTRES[k] - r))


def channels(c, width):
    return max(8, int(round(c * width)))


def conv_bn(cin, cout):
    return [nn.Conv2d(cin, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True)]


class SandFCN(nn.Module):
    def __init__(self, num_classes, width=0.125, input_size=224, num_aspect=7, dropout=0.5):
        super().__init__()
        if input_size % STRIDE != 0 or input_size < STRIDE:
            raise ValueError(f"input_size must be a positive multiple of {STRIDE}, got {input_size}")
        self.num_classes, self.width, self.input_size = num_classes, width, input_size
        k = input_size // STRIDE
        layers, cin, pools = [], 3, 0
        self.block2_end = None
        for v in VGG16:
            if v == "M":
                layers.append(nn.MaxPool2d(2, 2))
                pools += 1
                if pools == 2:
                    self.block2_end = len(layers)
            else:
                layers += conv_bn(cin, channels(v, width))
                cin = channels(v, width)
        self.features = nn.Sequential(*layers)
        fc = channels(4096, width)
        self.classifier = nn.Sequential(
            nn.Conv2d(cin, fc, k), nn.ReLU(inplace=True), nn.Dropout2d(dropout),
            nn.Conv2d(fc, fc, 1), nn.ReLU(inplace=True), nn.Dropout2d(dropout),
            nn.Conv2d(fc, num_classes + 1, 1))
        c2 = channels(128, width)
        ca = channels(256, width)
        self.aspect = nn.Sequential(
            *conv_bn(c2, ca), nn.MaxPool2d(2, 2),
            *conv_bn(ca, ca), nn.MaxPool2d(2, 2),
            nn.MaxPool2d(2, 2),
            nn.Conv2d(ca, ca, k), nn.ReLU(inplace=True),
            nn.Conv2d(ca, num_aspect, 1))
        # Fixed normalisation inside the graph, so C++ feeds plain 0..255 RGB.
        self.register_buffer("mean", torch.tensor([123.7, 116.3, 103.5]).view(1, 3, 1, 1))
        self.register_buffer("inv_std", 1.0 / torch.tensor([58.4, 57.1, 57.4]).view(1, 3, 1, 1))

    def logits(self, x):
        x = (x - self.mean) * self.inv_std
        c2 = self.features[: self.block2_end](x)
        feat = self.features[self.block2_end:](c2)
        return self.classifier(feat), self.aspect(c2)

    # Temperature of the class softmax (calibration, train.py --calib): the exported class_prob is
    # softmax(logits / temperature). 1 = uncalibrated; the division is left out of the graph then.
    temperature = 1.0

    def forward(self, x):
        cls, asp = self.logits(x)
        if self.temperature != 1.0:
            cls = cls / self.temperature
        return torch.softmax(cls, dim=1), torch.softmax(asp, dim=1)


def output_size(n, input_size):
    """Cells along a side of length n (the network's grid formula)."""
    return n // STRIDE - input_size // STRIDE + 1


def fold_batchnorm(model):
    """A copy for export with every Conv+BatchNorm pair replaced by one Conv (eval statistics)."""
    import copy
    m = copy.deepcopy(model).eval()

    def fold(seq):
        out, i = [], 0
        mods = list(seq)
        while i < len(mods):
            a = mods[i]
            if isinstance(a, nn.Conv2d) and i + 1 < len(mods) and isinstance(mods[i + 1], nn.BatchNorm2d):
                bn = mods[i + 1]
                scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
                conv = nn.Conv2d(a.in_channels, a.out_channels, a.kernel_size, a.stride, a.padding, bias=True)
                conv.weight.data = a.weight.data * scale.view(-1, 1, 1, 1)
                b = a.bias.data if a.bias is not None else torch.zeros_like(bn.running_mean)
                conv.bias.data = (b - bn.running_mean) * scale + bn.bias
                out.append(conv)
                i += 2
            else:
                out.append(a)
                i += 1
        return out

    feats = fold(m.features)
    # block2_end counts layers before folding; recount after removing BatchNorms.
    removed = sum(isinstance(x, nn.BatchNorm2d) for x in list(m.features)[: m.block2_end])
    m.block2_end -= removed
    m.features = nn.Sequential(*feats)
    m.aspect = nn.Sequential(*fold(m.aspect))
    return m


def export_onnx(model, path, opset=11):
    """Writes the softmax-inside graph with dynamic H and W. Opset 11: what OpenCV 4.6's cv::dnn
    reads; torch exports softmax over channels there as transpose + softmax(last axis) + transpose,
    which cv::dnn imports correctly (checked by tests/test_detector.cpp)."""
    m = fold_batchnorm(model)
    s = model.input_size
    dummy = torch.zeros(1, 3, s, s)
    torch.onnx.export(m, dummy, path, opset_version=opset, input_names=["rgb"],
                      output_names=["class_prob", "aspect_prob"],
                      dynamic_axes={"rgb": {2: "height", 3: "width"},
                                    "class_prob": {2: "rows", 3: "cols"},
                                    "aspect_prob": {2: "rows", 3: "cols"}},
                      do_constant_folding=True)
    return m
