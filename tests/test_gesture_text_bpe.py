"""The text path through a RoBERTa-style byte-level BPE tokenizer (what data2vec-text uses) and the real
``Data2VecTextModel`` with a tiny random config: sub-word tokens, leading-space markers and punctuation
must each land on the frames of the word they belong to."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("torch")
transformers = pytest.importorskip("transformers")
tokenizers = pytest.importorskip("tokenizers")

from embody.gesture.features import FPS, TextFeatures, Word  # noqa: E402

TRAIN_TEXT = [
    "so we went there and it was big, really big.",
    "the robot waves its hands when it talks to people.",
    "hello there! do you see what I mean?",
    "we gesture while we speak, and they listen.",
] * 20

WORDS = [
    Word(0.10, 0.50, "Hello,"),
    Word(0.60, 1.40, "unbelievably"),  # not in the training text: several sub-word tokens
    Word(1.50, 1.90, "robots!"),
    Word(2.20, 3.00, "they gesture"),  # one entry of two words: its interval is split between them
]


@pytest.fixture(scope="module")
def bpe_text_model(tmp_path_factory):
    import torch

    root = tmp_path_factory.mktemp("roberta_bpe")
    bpe = tokenizers.ByteLevelBPETokenizer()
    specials = ["<s>", "<pad>", "</s>", "<unk>", "<mask>"]
    bpe.train_from_iterator(TRAIN_TEXT, vocab_size=600, min_frequency=2, special_tokens=specials)
    bpe.save_model(str(root))  # vocab.json + merges.txt, the files of RoBERTa's tokenizer
    tok = transformers.RobertaTokenizerFast(str(root / "vocab.json"), str(root / "merges.txt"))
    tok.save_pretrained(root)
    torch.manual_seed(0)
    cfg = transformers.Data2VecTextConfig(
        vocab_size=len(tok), hidden_size=16, num_hidden_layers=1, num_attention_heads=2,
        intermediate_size=32, max_position_embeddings=64, pad_token_id=tok.pad_token_id,
    )  # fmt: skip
    transformers.Data2VecTextModel(cfg).save_pretrained(root)
    return str(root)


def test_tokenizer_is_byte_level_bpe_with_space_markers(bpe_text_model):
    tok = TextFeatures(bpe_text_model).tokenizer
    pieces = tok.tokenize("Hello, unbelievably robots!")
    assert "Ġrobot" in pieces  # a word after a space carries the space marker
    assert "Ġunbelievably" not in pieces  # an unseen word is split into sub-words
    assert "," in pieces and "!" in pieces  # punctuation is a token of its own


def test_sub_words_and_punctuation_align_to_their_words(bpe_text_model):
    fx = TextFeatures(bpe_text_model)
    vecs, owner = fx.token_vectors(WORDS)
    # a bare space marker is the separating space: it is encoded but belongs to no word
    tokens = [t for t in fx.tokenizer.tokenize("Hello, unbelievably robots! they gesture") if t != "Ġ"]
    assert len(owner) == len(tokens) == len(vecs)
    text = ["Hello,", "unbelievably", "robots!", "they", "gesture"]
    # each unit's tokens, joined without the space marker, spell the unit
    for u, word in enumerate(text):
        spelled = "".join(t for t, o in zip(tokens, owner, strict=True) if o == u).replace("Ġ", "")
        assert spelled == word
    assert owner.count(1) >= 3  # "unbelievably" is split into sub-words
    assert owner == sorted(owner)

    n = int(3.5 * FPS)
    feats = fx(WORDS, n)
    frames_of = {
        0: range(3, 15), 1: range(18, 42), 2: range(45, 57), 3: range(66, 78), 4: range(78, 90)
    }  # fmt: skip  # ceil(start * 30) .. ceil(end * 30) - 1; the two-word entry split at 2.6 s
    speaking = np.zeros(n, bool)
    for u, frames in frames_of.items():
        speaking[list(frames)] = True
        toks = [t for t, o in enumerate(owner) if o == u]
        rows = feats[list(frames)]
        # the word's frames hold exactly its tokens' vectors, in token order, each over a run of frames
        got = [next(t for t in toks if np.allclose(r, vecs[t])) for r in rows]
        assert got == sorted(got) and set(got) == set(toks)
    assert not feats[~speaking].any()  # silence between and after the words is zero
