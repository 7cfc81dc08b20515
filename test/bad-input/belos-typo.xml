<ParameterList name="FracH2">
  <ParameterList name="Case 2 steady">
    <ParameterList name="Belos">
      <Parameter name="Convergence Tolerence" type="double" value="1e-8"/>
    </ParameterList>
  </ParameterList>
</ParameterList>
