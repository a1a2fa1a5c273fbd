"""Sentences for the synthetic co-speech corpus: everyday talk that calls for every gesture family.

Written for this project. Each sentence mixes function words with words that trigger deictic, iconic,
metaphoric or beat gestures in :mod:`embody.data.synthetic_gestures`, so that a model trained on the
corpus has to listen to *which* words are said and *when*, not only to loudness.
"""

from __future__ import annotations

import numpy as np

SENTENCES = (
    "Look over there, it is huge.",
    "I think this is a really small thing.",
    "You should try it again.",
    "The whole world is turning around.",
    "We went up the hill and looked at the sky.",
    "That one is mine, and this one is yours.",
    "It was a tiny little house by the river.",
    "Everyone was talking at the same time.",
    "I told you, it goes round and round.",
    "Put it over here, next to the window.",
    "My brother built something enormous last summer.",
    "Honestly, I have never seen anything like it.",
    "Prices keep going up every single year.",
    "Just a little bit more, and we are done.",
    "Those people over there are waiting for you.",
    "The market was wide open and full of colour.",
    "I really believe we can finish this together.",
    "Turn left at the corner, then walk straight on.",
    "It is the biggest problem we have right now.",
    "You know, the meeting took forever.",
    "She lifted the box high above her head.",
    "We talked about everything, all night long.",
    "This is exactly what I wanted to show you.",
    "The road goes around the lake and back again.",
    "Only a few people came to the concert.",
    "Look, the train is coming now.",
    "I was so surprised, I could not say anything.",
    "Remember, the answer is always the same.",
    "Here is the plan, and there is the problem.",
    "Our team worked very hard on it.",
    "The mountains were huge and the valley was small.",
    "Could you pass me that, please?",
    "Absolutely, that is a wonderful idea.",
    "First we listen, then we answer, and then we move.",
    "It rolled down the stairs and around the corner.",
    "They built a tower that reached the top of the clouds.",
)


def utterance(rng: np.random.Generator, n_sentences: tuple[int, int] = (2, 4)) -> str:
    """A few sentences drawn without replacement: one speaking turn."""
    k = int(rng.integers(n_sentences[0], n_sentences[1] + 1))
    picks = rng.choice(len(SENTENCES), size=k, replace=False)
    return " ".join(SENTENCES[i] for i in picks)
