"""The spec-inference networks: `plans` (the paper's seq2seq model) and `aligned` (frame-aligned classifiers).

Both read N demonstrations at once (B programs x k demos packed as N = B*k sequences; demos are
encoded and decoded independently, as in the paper) as float frames [N, T, H, W, C] with lengths [N]
(number of states), and both give the same things:

* `forward(frames, lengths, targets=None) -> (Logits, Losses | None)`, nanoGPT's shape, so that
  `model(...)` is the training computation and torch.compile, forward hooks and
  DistributedDataParallel see it: with `Targets` the teacher-forced logits and the training loss
  (action loss + perception loss, perception summed over primitives as in PLANS'
  `model/model_ours.py`) with teacher-forced token accuracies; without, the logits `decode` reads
  (`plans`: those of greedy decoding);
* `losses(...)`: the `Losses` of `forward` with targets (kept for callers of the older API);
* `decode(...)`: a `Prediction` with greedy tokens and the confidence (softmax probability of the
  chosen class) of each, for the actions, the end token <e>, and every perception of every state.

`plans` (paper appendix; PLANS' `model/model_ours.py`; docs/neural.md), with the original's two bugs
fixed:
per-frame CNN (3x3, stride 2, LeakyReLU(0.2) then batch norm) run on the valid frames only, so padded
frames never enter the batch-norm statistics; a 512-unit LSTM encoder; an action decoder and a
perception decoder, each a 512-unit LSTM with unscaled multiplicative Luong attention over the
encoder outputs, input feeding and a linear (no tanh) attention layer, started from the encoder's
final (h, c) the right way round and from one start token used by teacher forcing and greedy
decoding alike. The action decoder emits one of A actions or <e>; the perception decoder emits, for
each state, a {false, true} softmax per primitive, conditioned on the previous state's perceptions.

`aligned` uses what demo2program data guarantees (one frame per state, one action between
consecutive frames): the same CNN; action t is classified from frames (t, t+1), the perceptions of
state t from frame t. No decoder: it knows the number of frames, so <e> is placed right after the
last action with confidence 1 and it never fails to end (docs/neural.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from plans_py.data.loader import IGNORE
from plans_py.neural.data import Shapes
from plans_py.tunables import value

ARCHITECTURES = ("plans", "aligned", "paired")
HIDDEN = 512  # LSTM units of the encoder and both decoders (paper appendix)
CNN_CHANNELS = {"karel": (16, 32, 48), "vizdoom": (16, 32, 48, 48, 48)}  # paper appendix
LEAKY_SLOPE = 0.2  # demo2program ops.py
BN_EPS, BN_MOMENTUM = 1e-3, 0.1  # TF batch norm defaults: eps 1e-3, decay 0.9
ALIGNED_HIDDEN = value("neural.aligned_hidden")  # width of the aligned model's classifier heads
# The aligned heads read every CNN layer whose flattened output is at most this wide, and always the last
# (Karel: 256 + 128 + 48; ViZDoom: only the last, 432, as its early maps are 25,600 wide).
ALIGNED_MAX_LAYER_FEATURES = value("neural.aligned_max_layer_features")  # where it was chosen: plans_py.tunables


@dataclass(frozen=True)
class Losses:
    total: torch.Tensor
    action: torch.Tensor
    perception: torch.Tensor
    action_accuracy: torch.Tensor  # teacher-forced token accuracy over valid positions (<e> included)
    perception_accuracy: torch.Tensor


@dataclass(frozen=True)
class Targets:
    """What the network is trained to output, as `loader.py` pads it (IGNORE outside the demo)."""

    actions: torch.Tensor  # [N, T] long: action indices, then <e>, then IGNORE
    perceptions: torch.Tensor  # [N, T, P] long in {0, 1}, IGNORE past the last state
    # [P, 2] weight of each primitive's false and true class in the perception loss ([train]
    # balance_perceptions, neural/balance.py); None: every token weighs the same.
    perception_weights: torch.Tensor | None = None


@dataclass(frozen=True)
class Logits:
    """Unnormalised scores; position t of `actions` is action t (the token after state t)."""

    actions: torch.Tensor  # plans: [N, T, A + 1] (<e> last); aligned / paired: [N, T - 1, A], one per frame pair
    perceptions: torch.Tensor  # [N, T, P, 2]: {false, true} per primitive and state


@dataclass(frozen=True)
class Prediction:
    """Greedy outputs for N demonstrations, padded to T steps."""

    actions: torch.Tensor  # [N, T] long, <e> = num_actions at position num_emitted
    action_conf: torch.Tensor  # [N, T] float
    num_actions: torch.Tensor  # [N] long: position of the first <e>, -1 when none was produced
    perceptions: torch.Tensor  # [N, T, P] bool, one vector per state
    perception_conf: torch.Tensor  # [N, T, P] float


class FrameEncoder(nn.Module):
    """Per-frame CNN: conv 3x3 stride 2 -> LeakyReLU(0.2) -> batch norm, per layer; flattened."""

    def __init__(self, frame: tuple[int, int, int], channels: tuple[int, ...]) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        previous = frame[2]
        for channels_out in channels:
            conv = nn.Conv2d(previous, channels_out, kernel_size=3, stride=2, padding=1)
            nn.init.xavier_uniform_(conv.weight)
            nn.init.zeros_(conv.bias)
            layers += [conv, nn.LeakyReLU(LEAKY_SLOPE), nn.BatchNorm2d(channels_out, eps=BN_EPS, momentum=BN_MOMENTUM)]
            previous = channels_out
        self.net = nn.Sequential(*layers)
        # Feature sizes by arithmetic (a probe forward pass would move the batch-norm statistics).
        height, width, sizes = frame[0], frame[1], []
        for channels_out in channels:
            height, width = (height - 1) // 2 + 1, (width - 1) // 2 + 1  # 3x3, stride 2, padding 1
            sizes.append(channels_out * height * width)
        self.out_dim = sizes[-1]
        self.all_layers_dim = sum(size for size in sizes[:-1] if size <= ALIGNED_MAX_LAYER_FEATURES) + sizes[-1]

    def forward(self, frames: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
        """[N, T, H, W, C] -> [N, T, F]; only frames t < length are encoded (and seen by batch norm)."""
        n, t = frames.shape[:2]
        valid = valid_mask(lengths, t)
        encoded = self.net(frames[valid].permute(0, 3, 1, 2)).flatten(1)
        out = encoded.new_zeros(n, t, encoded.shape[1])
        out[valid] = encoded
        return out

    def encode_valid(self, frames: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
        """[N, T, H, W, C] -> [M, all_layers_dim] for the M real frames, in (demo, time) order."""
        return self.encode_packed(frames[valid_mask(lengths, frames.shape[1])])

    def encode_packed(self, frames: torch.Tensor) -> torch.Tensor:
        """[M, H, W, C] -> [M, all_layers_dim]: the flattened outputs (after batch norm) of the last layer
        and of every earlier one at most ALIGNED_MAX_LAYER_FEATURES wide, concatenated: early layers keep
        the spatial detail that the last one compresses away."""
        x = frames.permute(0, 3, 1, 2)
        outputs = []
        for index, layer in enumerate(self.net):
            x = layer(x)
            last = index == len(self.net) - 1
            if isinstance(layer, nn.BatchNorm2d) and (last or x[0].numel() <= ALIGNED_MAX_LAYER_FEATURES):
                outputs.append(x.flatten(1))
        return torch.cat(outputs, dim=1)


def valid_mask(lengths: torch.Tensor, steps: int) -> torch.Tensor:
    return torch.arange(steps, device=lengths.device)[None, :] < lengths[:, None]


def perception_loss(logits: torch.Tensor, targets: torch.Tensor,
                    weights: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """logits [N, T, P, 2], targets [N, T] (IGNORE past the end): summed per-primitive mean CE, accuracy.

    With `weights` [P, 2] each primitive's mean is weighted by class (sum of w[y] CE / sum of w[y])."""
    p = logits.shape[2]
    per_primitive = F.cross_entropy(
        logits.permute(0, 3, 1, 2).float(), targets, ignore_index=IGNORE, reduction="none"
    )  # [N, T, P]
    valid = targets != IGNORE
    if weights is None:
        counts = valid.sum(dim=(0, 1)).clamp(min=1)
        loss = (per_primitive.sum(dim=(0, 1)) / counts).sum()
    else:
        token_weights = torch.where(valid, weights[torch.arange(p, device=targets.device), targets.clamp(min=0)], 0.0)
        loss = ((per_primitive * token_weights).sum(dim=(0, 1)) / token_weights.sum(dim=(0, 1)).clamp(min=1e-12)).sum()
    correct = (logits.argmax(-1) == targets) & valid
    accuracy = correct.sum().float() / valid.sum().clamp(min=1) if p else loss.new_zeros(())
    return loss, accuracy


def action_loss(logits: torch.Tensor, targets: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """logits [N, T, C], targets [N, T] (IGNORE outside the demo): mean CE over valid positions, accuracy."""
    loss = F.cross_entropy(logits.flatten(0, 1).float(), targets.flatten(), ignore_index=IGNORE)
    valid = targets != IGNORE
    accuracy = ((logits.argmax(-1) == targets) & valid).sum().float() / valid.sum().clamp(min=1)
    return loss, accuracy


def _padded(steps: list[torch.Tensor], length: int) -> torch.Tensor:
    """Per-step logits [N, ...] stacked to [N, length, ...], zeros for the steps a decoder did not run."""
    stacked = torch.stack(steps, dim=1)
    if stacked.shape[1] == length:
        return stacked
    out = stacked.new_zeros(stacked.shape[0], length, *stacked.shape[2:])
    out[:, : stacked.shape[1]] = stacked
    return out


def softmax_choice(logits: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The argmax class and its softmax probability (the paper's token confidence)."""
    probs = torch.softmax(logits.float(), dim=-1)
    conf, choice = probs.max(dim=-1)
    return choice, conf


# -- plans --------------------------------------------------------------------------------------------


class AttentionDecoder(nn.Module):
    """An LSTM decoder with Luong attention and input feeding (TF AttentionWrapper semantics).

    Cell input = [input embedding; previous attention vector]. `step` takes the embedding's share of
    the gates precomputed (the caller looks it up in a per-symbol table, see PlansModel.gate_tables).
    """

    def __init__(self, embed_dim: int, memory_dim: int, hidden: int = HIDDEN) -> None:
        super().__init__()
        self.hidden = hidden
        self.input_gates = nn.Linear(embed_dim, 4 * hidden)  # gate order i, f, g, o
        self.recurrent_gates = nn.Linear(2 * hidden, 4 * hidden, bias=False)  # on [attention; h]
        self.memory_layer = nn.Linear(memory_dim, hidden, bias=False)  # Luong keys
        self.attention_layer = nn.Linear(hidden + memory_dim, hidden, bias=False)  # no tanh (TF1 behaviour)
        with torch.no_grad():
            self.input_gates.bias.zero_()
            self.input_gates.bias[hidden : 2 * hidden] = 1.0  # forget bias 1, as TF's BasicLSTMCell

    def start(self, memory: torch.Tensor, memory_lengths: torch.Tensor, h: torch.Tensor, c: torch.Tensor):
        keys = self.memory_layer(memory)
        masked = ~valid_mask(memory_lengths, memory.shape[1])
        attention = h.new_zeros(h.shape[0], self.hidden)
        return (h, c, attention), (keys, memory, masked)

    def step(self, gates_in: torch.Tensor, state, memory_pack):
        h, c, attention = state
        keys, memory, masked = memory_pack
        gates = gates_in + self.recurrent_gates(torch.cat([attention, h], dim=-1))
        i, f, g, o = gates.chunk(4, dim=-1)
        c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
        h = torch.sigmoid(o) * torch.tanh(c)
        scores = torch.bmm(keys, h.unsqueeze(-1)).squeeze(-1).float()  # unscaled multiplicative score
        weights = torch.softmax(scores.masked_fill(masked, float("-inf")), dim=-1).to(memory.dtype)
        context = torch.bmm(weights.unsqueeze(1), memory).squeeze(1)
        attention = self.attention_layer(torch.cat([h, context], dim=-1))
        return (h, c, attention), attention


class SpecModel(nn.Module):
    """What every spec-inference network shares: `losses()`, the training loss of `forward` with targets."""

    def losses(self, frames, lengths, action_targets, perception_targets) -> Losses:
        losses = self(frames, lengths, Targets(action_targets, perception_targets))[1]
        assert losses is not None
        return losses


class PlansModel(SpecModel):
    arch = "plans"

    def __init__(self, shapes: Shapes, hidden: int = HIDDEN) -> None:
        super().__init__()
        self.shapes = shapes
        a, p = shapes.num_actions, shapes.num_perceptions
        self.end_token = a
        self.action_start = a + 1  # the one start token, for teacher forcing and greedy decoding
        self.cnn = FrameEncoder(shapes.frame, CNN_CHANNELS[shapes.env])
        self.encoder = nn.LSTM(self.cnn.out_dim, hidden, batch_first=True)
        with torch.no_grad():
            self.encoder.bias_ih_l0[hidden : 2 * hidden] = 1.0  # forget bias 1 (TF), PyTorch order i, f, g, o
            self.encoder.bias_hh_l0.zero_()
        self.action_embedding = nn.Embedding(a + 2, hidden)  # actions, <e>, start
        # One embedding row per (primitive, value) with value in {false, true, start}; a state's input
        # is the sum over its primitives.
        self.perception_embedding = nn.Embedding(3 * p, hidden)
        for embedding in (self.action_embedding, self.perception_embedding):
            nn.init.uniform_(embedding.weight, -0.01, 0.01)
        self.action_decoder = AttentionDecoder(hidden, hidden, hidden)
        self.perception_decoder = AttentionDecoder(hidden, hidden, hidden)
        self.action_out = nn.Linear(hidden, a + 1, bias=False)
        self.perception_out = nn.Linear(hidden, 2 * p, bias=False)
        self.register_buffer("primitive_offsets", torch.arange(p) * 3, persistent=False)

    def encode(self, frames: torch.Tensor, lengths: torch.Tensor):
        features = self.cnn(frames, lengths)
        packed = nn.utils.rnn.pack_padded_sequence(features, lengths.cpu(), batch_first=True, enforce_sorted=False)
        outputs, (h, c) = self.encoder(packed)
        memory, _ = nn.utils.rnn.pad_packed_sequence(outputs, batch_first=True, total_length=frames.shape[1])
        return memory, h[0], c[0]  # decoder state = encoder (h, c), the right way round

    def gate_tables(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Each decoder's input-gate share per input symbol: embedding then linear, precomputed once.

        A decoder input is an embedding (actions) or a sum of embeddings (one per perception primitive
        and value), and its gate share is linear in it, so a table lookup replaces a matrix product."""
        actions = self.action_decoder.input_gates(self.action_embedding.weight)  # [A + 2, 4H], bias included
        percepts = F.linear(self.perception_embedding.weight, self.perception_decoder.input_gates.weight)  # [3P, 4H]
        return actions, percepts

    def perception_gates(self, table: torch.Tensor, values: torch.Tensor) -> torch.Tensor:
        """values [..., P] in {0, 1, 2 = start} -> the perception decoder's input-gate share [..., 4H]."""
        bias = self.perception_decoder.input_gates.bias
        return F.embedding(values + self.primitive_offsets, table).sum(dim=-2) + bias

    def _teacher_forced(self, decoder, gates_in, memory, lengths, h, c, steps):
        state, pack = decoder.start(memory, lengths, h, c)
        outputs = []
        for t in range(steps):
            state, attention = decoder.step(gates_in[:, t], state, pack)
            outputs.append(attention)
        return torch.stack(outputs, dim=1)

    def forward(
        self, frames: torch.Tensor, lengths: torch.Tensor, targets: Targets | None = None
    ) -> tuple[Logits, Losses | None]:
        """Teacher-forced logits and the training losses with `targets`; the greedy decoder's logits without."""
        if targets is None:
            return self._greedy(frames, lengths)[1], None
        steps = int(lengths.max())
        memory, h, c = self.encode(frames, lengths)
        action_targets, perception_targets = targets.actions[:, :steps], targets.perceptions[:, :steps]
        n = frames.shape[0]
        previous_actions = action_targets[:, :-1].clamp(min=0)  # IGNORE only occurs after <e>: any value does
        action_inputs = torch.cat([previous_actions.new_full((n, 1), self.action_start), previous_actions], 1)
        start = perception_targets.new_full((n, 1, self.shapes.num_perceptions), 2)
        perception_inputs = torch.cat([start, perception_targets[:, :-1].clamp(min=0)], 1)
        action_table, perception_table = self.gate_tables()
        action_hidden = self._teacher_forced(
            self.action_decoder, F.embedding(action_inputs, action_table), memory, lengths, h, c, steps
        )
        perception_hidden = self._teacher_forced(
            self.perception_decoder, self.perception_gates(perception_table, perception_inputs), memory, lengths,
            h, c, steps,
        )
        a_logits = self.action_out(action_hidden)
        a_loss, a_acc = action_loss(a_logits, action_targets)
        p_logits = self.perception_out(perception_hidden).unflatten(-1, (self.shapes.num_perceptions, 2))
        p_loss, p_acc = perception_loss(p_logits, perception_targets, targets.perception_weights)
        return Logits(a_logits, p_logits), Losses(a_loss + p_loss, a_loss, p_loss, a_acc, p_acc)

    @torch.no_grad()
    def decode(self, frames: torch.Tensor, lengths: torch.Tensor) -> Prediction:
        return self._greedy(frames, lengths)[0]

    def _greedy(self, frames: torch.Tensor, lengths: torch.Tensor) -> tuple[Prediction, Logits]:
        """Greedy decoding, each decoder fed its own argmax; the logits of every step it ran (zeros after)."""
        n, max_len, p = frames.shape[0], self.shapes.max_len, self.shapes.num_perceptions
        memory, h, c = self.encode(frames, lengths)
        action_table, perception_table = self.gate_tables()
        device = frames.device
        actions = torch.zeros(n, max_len, dtype=torch.long, device=device)
        action_conf = torch.zeros(n, max_len, device=device)
        ended = torch.full((n,), -1, dtype=torch.long, device=device)
        decoder = self.action_decoder
        state, pack = decoder.start(memory, lengths, h, c)
        token = torch.full((n,), self.action_start, dtype=torch.long, device=device)
        action_logits = []
        for t in range(max_len):
            state, attention = decoder.step(F.embedding(token, action_table), state, pack)
            action_logits.append(self.action_out(attention))
            token, conf = softmax_choice(action_logits[-1])
            actions[:, t], action_conf[:, t] = token, conf
            ended = torch.where((ended < 0) & (token == self.end_token), t, ended)
            if bool((ended >= 0).all()):
                break
        # Perceptions for the states up to and including the one at which <e> was emitted.
        states_needed = int(torch.where(ended >= 0, ended + 1, max_len).max())
        perceptions = torch.zeros(n, max_len, p, dtype=torch.bool, device=device)
        perception_conf = torch.zeros(n, max_len, p, device=device)
        decoder = self.perception_decoder
        state, pack = decoder.start(memory, lengths, h, c)
        values = torch.full((n, p), 2, dtype=torch.long, device=device)
        perception_logits = []
        for t in range(states_needed):
            state, attention = decoder.step(self.perception_gates(perception_table, values), state, pack)
            perception_logits.append(self.perception_out(attention).unflatten(-1, (p, 2)))
            values, conf = softmax_choice(perception_logits[-1])
            perceptions[:, t], perception_conf[:, t] = values.bool(), conf
        prediction = Prediction(actions, action_conf, ended, perceptions, perception_conf)
        logits = Logits(_padded(action_logits, max_len), _padded(perception_logits, max_len))
        return prediction, logits


# -- aligned ------------------------------------------------------------------------------------------


def head(inputs: int, outputs: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(inputs, ALIGNED_HIDDEN), nn.LeakyReLU(LEAKY_SLOPE), nn.Linear(ALIGNED_HIDDEN, outputs)
    )


class AlignedModel(SpecModel):
    arch = "aligned"

    def __init__(self, shapes: Shapes) -> None:
        super().__init__()
        self.shapes = shapes
        self.end_token = shapes.num_actions
        self.cnn = FrameEncoder(shapes.frame, CNN_CHANNELS[shapes.env])
        width = self.cnn.all_layers_dim
        self.action_head = head(2 * width, shapes.num_actions)
        self.perception_head = head(width, 2 * shapes.num_perceptions)

    def _logits(self, frames, lengths):
        steps = int(lengths.max())
        # Everything runs on the M real frames only, packed in (demo, time) order: a batch is padded to
        # its longest demo, about twice the mean length. Padded positions get zero logits, read by nothing.
        features = self.cnn.encode_valid(frames[:, :steps], lengths)  # [M, F]
        in_frames = valid_mask(lengths, steps)
        perception_logits = features.new_zeros(*in_frames.shape, 2 * self.shapes.num_perceptions)
        perception_logits[in_frames] = self.perception_head(features)
        # Frame t of demo i is packed at first[i] + t; pair (t, t + 1) exists for t < length - 1.
        in_pairs = valid_mask(lengths - 1, steps - 1)
        demo, time = in_pairs.nonzero(as_tuple=True)
        current = (torch.cumsum(lengths, 0) - lengths)[demo] + time
        pairs = torch.cat([features[current], features[current + 1]], dim=1)
        action_logits = features.new_zeros(*in_pairs.shape, self.shapes.num_actions)
        action_logits[in_pairs] = self.action_head(pairs)
        return steps, action_logits, perception_logits.unflatten(-1, (self.shapes.num_perceptions, 2))

    def forward(
        self, frames: torch.Tensor, lengths: torch.Tensor, targets: Targets | None = None
    ) -> tuple[Logits, Losses | None]:
        """The logits (the same with or without targets: nothing is autoregressive) and, with `targets`,
        the training losses."""
        steps, action_logits, perception_logits = self._logits(frames, lengths)
        logits = Logits(action_logits, perception_logits)
        if targets is None:
            return logits, None
        # Only the real actions are learnt; <e> follows from the frame count.
        action_targets = targets.actions[:, : steps - 1]
        action_targets = action_targets.masked_fill(action_targets == self.end_token, IGNORE)
        a_loss, a_acc = action_loss(action_logits, action_targets)
        p_loss, p_acc = perception_loss(perception_logits, targets.perceptions[:, :steps], targets.perception_weights)
        return logits, Losses(a_loss + p_loss, a_loss, p_loss, a_acc, p_acc)

    @torch.no_grad()
    def decode(self, frames: torch.Tensor, lengths: torch.Tensor) -> Prediction:
        steps, action_logits, perception_logits = self._logits(frames, lengths)
        return self.decode_logits(lengths, steps, action_logits, perception_logits)

    def decode_logits(self, lengths: torch.Tensor, steps: int, action_logits: torch.Tensor,
                      perception_logits: torch.Tensor) -> Prediction:
        """The greedy Prediction read off `_logits`' output (or any scores of that shape: neural/tta.py
        averages two views' probabilities and passes their logarithms)."""
        n, max_len, p = lengths.shape[0], self.shapes.max_len, self.shapes.num_perceptions
        device = lengths.device
        actions = torch.zeros(n, max_len, dtype=torch.long, device=device)
        action_conf = torch.zeros(n, max_len, device=device)
        choice, conf = softmax_choice(action_logits)
        actions[:, : steps - 1], action_conf[:, : steps - 1] = choice, conf
        ended = lengths - 1  # <e> right after the last action, certain: the frame count says so
        rows = torch.arange(n, device=device)
        actions[rows, ended], action_conf[rows, ended] = self.end_token, 1.0
        after = ~valid_mask(lengths, max_len)
        actions, action_conf = actions.masked_fill(after, 0), action_conf.masked_fill(after, 0.0)
        perceptions = torch.zeros(n, max_len, p, dtype=torch.bool, device=device)
        perception_conf = torch.zeros(n, max_len, p, device=device)
        values, conf = softmax_choice(perception_logits)
        inside = valid_mask(lengths, steps).unsqueeze(-1)
        perceptions[:, :steps], perception_conf[:, :steps] = values.bool() & inside, conf * inside
        return Prediction(actions, action_conf, ended, perceptions, perception_conf)


# -- paired ---------------------------------------------------------------------------------------------

# `paired` widens the frame CNN and gives the action its own CNN over the two frames stacked as one
# picture (early fusion): an action shows as motion between the frames (a turn shifts the whole view,
# a step scales it), which a per-frame CNN has already pooled away before the late-fused `aligned`
# action head sees it. ViZDoom's INTARGET asks whether the screen centre lies inside a monster's box,
# a detail of a few pixels, so the perception head also reads a small CNN over the central crop.
PAIRED_CHANNELS = value("neural.paired_channels")
# The pair CNN sees the stacked frames averaged over POOLxPOOL blocks: motion is a whole-view change,
# and at half resolution the pair CNN costs a quarter of a frame CNN.
PAIR_POOL = value("neural.pair_pool")
PAIR_CHANNELS = value("neural.pair_channels")
CENTER_CROP = value("neural.center_crop")  # side of the central square (pixels) read at full resolution
CENTER_CHANNELS = value("neural.center_channels")
PIXEL_SCALE = {"karel": 1.0, "vizdoom": 1 / 255}  # ViZDoom frames are 0-255 pixel values


class PairedModel(AlignedModel):
    arch = "paired"

    def __init__(self, shapes: Shapes) -> None:
        nn.Module.__init__(self)
        self.shapes = shapes
        self.end_token = shapes.num_actions
        height, width, channels = shapes.frame
        widths = PAIRED_CHANNELS[shapes.env]
        self.scale = PIXEL_SCALE[shapes.env]
        self.cnn = FrameEncoder(shapes.frame, widths)
        self.pool = PAIR_POOL[shapes.env]
        pooled = ((height - self.pool) // self.pool + 1, (width - self.pool) // self.pool + 1, 2 * channels)
        self.pair_cnn = FrameEncoder(pooled, PAIR_CHANNELS[shapes.env])
        self.crop = CENTER_CROP.get(shapes.env, 0)
        frame_width = self.cnn.all_layers_dim
        if self.crop:
            self.center_cnn = FrameEncoder((self.crop, self.crop, channels), CENTER_CHANNELS)
            frame_width += self.center_cnn.all_layers_dim
        self.action_head = head(self.pair_cnn.all_layers_dim + 2 * frame_width, shapes.num_actions)
        self.perception_head = head(frame_width, 2 * shapes.num_perceptions)

    def _center(self, frames: torch.Tensor) -> torch.Tensor:
        """The central crop x crop pixels of packed frames [M, H, W, C]."""
        top, left = (frames.shape[1] - self.crop) // 2, (frames.shape[2] - self.crop) // 2
        return frames[:, top : top + self.crop, left : left + self.crop]

    def _logits(self, frames, lengths):
        steps = int(lengths.max())
        in_frames = valid_mask(lengths, steps)
        # Everything runs on the M real frames, packed in (demo, time) order, and on the real pairs: a
        # batch is padded to its longest demo, and scaling or stacking the padding would cost as much
        # memory traffic as the CNNs themselves.
        packed = frames[:, :steps][in_frames] * self.scale  # [M, H, W, C]
        features = self.cnn.encode_packed(packed)
        if self.crop:
            features = torch.cat([features, self.center_cnn.encode_packed(self._center(packed))], dim=1)
        perception_logits = features.new_zeros(*in_frames.shape, 2 * self.shapes.num_perceptions)
        perception_logits[in_frames] = self.perception_head(features)
        # Pair t of demo i stacks its frames t and t + 1 (packed at first[i] + t and the next) along the
        # channels; it exists for t < length - 1.
        in_pairs = valid_mask(lengths - 1, steps - 1)
        demo, time = in_pairs.nonzero(as_tuple=True)
        current = (torch.cumsum(lengths, 0) - lengths)[demo] + time
        action_logits = features.new_zeros(*in_pairs.shape, self.shapes.num_actions)
        if len(demo):
            stacked = torch.cat([packed[current], packed[current + 1]], dim=-1)  # [pairs, H, W, 2C]
            if self.pool > 1:
                stacked = F.avg_pool2d(stacked.permute(0, 3, 1, 2), self.pool).permute(0, 2, 3, 1)
            inputs = torch.cat([self.pair_cnn.encode_packed(stacked), features[current], features[current + 1]], dim=1)
            action_logits[in_pairs] = self.action_head(inputs)
        return steps, action_logits, perception_logits.unflatten(-1, (self.shapes.num_perceptions, 2))


def build_model(arch: str, shapes: Shapes) -> nn.Module:
    if arch == "plans":
        return PlansModel(shapes)
    if arch == "aligned":
        return AlignedModel(shapes)
    if arch == "paired":
        return PairedModel(shapes)
    raise ValueError(f"unknown architecture {arch!r}; expected one of {', '.join(ARCHITECTURES)}")
