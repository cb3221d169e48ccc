//! Small neural networks on ndarray: dense layers, activations, softmax, Adam.
//! Not implemented yet.
