/* A shared library that is not a trocar plugin: no descriptor symbol. */
int some_function(int x) { return x + 1; }
